"""The sweep machinery: the config schema and its validation, the pre-flight check, the runner
(one Hydra job = one experiment), the experiment lock, the resource limits, progress, and the
command line of `python -m predrl` (`predrl.experiment.cli`)."""
