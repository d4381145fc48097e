# The paper's prediction-step study: s in {2, 3, 4, 5, 6},
# each value x agent in {mpc, rql, sql}: one experiment (30 runs x 600 s) per combination.
#   make sweep-step            (full size; QUICK=1: 3 runs x 5 s into results/step-quick)
#   python -m predrl --config-dir sweeps --config-name step [overrides]
# Results: <results_dir>/step/runs/...; rerunning the same command resumes.
defaults:
  - config
  - _self_

study: step
# the hyper-parameters not swept stay at the baseline (predrl/studies/baseline.py)
experiment:
  runs: 30
  t_final: 600.0       # [s]

hydra:
  mode: MULTIRUN       # no -m needed
  sweeper:
    params:
      agent: mpc,rql,sql
      step_multiplier: 2,3,4,5,6
