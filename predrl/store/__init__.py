"""Where runs are kept: the run-file contract (`runformat`, standard library only), the writer
(`storage`) and the reader (`results`, behind `predrl.read_runs`)."""
