# The paper's sampling-time study with the agents beyond the paper's three (docs/agents.md):
# delta in {0.001, 0.005, 0.01, 0.015, 0.02}, each value x agent in {mpc, rql, sql, rpv,
# rql_diag, rql_td}: one experiment (30 runs x 120 s) per combination, every agent on the
# same runs (CALF is not here: ENDI has no nominal policy).
#   python -m predrl --config-dir sweeps --config-name sampling-agents [overrides]
# Results: <results_dir>/sampling-agents/runs/...; rerunning the same command resumes.
defaults:
  - config
  - _self_

study: sampling-agents
# the hyper-parameters not swept stay at the baseline (predrl/baseline.py)
experiment:
  runs: 30
  t_final: 120.0       # [s]: a fifth of the paper's 600 s (keeps the extra `make paper` time within 20 min)

hydra:
  mode: MULTIRUN       # no -m needed
  sweeper:
    params:
      agent: mpc,rql,sql,rpv,rql_diag,rql_td
      sampling_time: 0.001,0.005,0.01,0.015,0.02
