# The paper's horizon study: N in {1, ..., 10},
# each value x agent in {mpc, rql, sql}: one experiment (30 runs x 600 s) per combination.
#   make sweep-horizon            (full size; QUICK=1: 3 runs x 5 s into results/horizon-quick)
#   python -m predrl --config-dir sweeps --config-name horizon [overrides]
# Results: <results_dir>/horizon/runs/...; rerunning the same command resumes.
defaults:
  - config
  - _self_

study: horizon
# the hyper-parameters not swept stay at the baseline (predrl/studies/baseline.py)
experiment:
  runs: 30
  t_final: 600.0       # [s]

hydra:
  mode: MULTIRUN       # no -m needed
  sweeper:
    params:
      agent: mpc,rql,sql
      horizon: range(1,11)
