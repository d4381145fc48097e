# The paper's sampling-time study: delta in {0.001, 0.005, 0.01, 0.015, 0.02},
# each value x agent in {mpc, rql, sql}: one experiment (30 runs x 600 s) per combination.
#   make sweep-sampling            (full size; QUICK=1: 3 runs x 5 s into results/sampling-quick)
#   python -m predrl --config-dir sweeps --config-name sampling [overrides]
# Results: <results_dir>/sampling/runs/...; rerunning the same command resumes.
defaults:
  - config
  - _self_

study: sampling
# the hyper-parameters not swept stay at the baseline (predrl/studies/baseline.py)
experiment:
  runs: 30
  t_final: 600.0       # [s]

hydra:
  mode: MULTIRUN       # no -m needed
  sweeper:
    params:
      agent: mpc,rql,sql
      sampling_time: 0.001,0.005,0.01,0.015,0.02
