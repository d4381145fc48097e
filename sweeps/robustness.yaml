# Robustness to model error and measurement noise (docs/beyond-the-paper.md): MPC, RQL and SQL
# on ENDI at the paper's baseline (δ = 0.01, s = 2, N = 5), the predictor's mass and inertia
# both off by -20 … +20 % (agent.model.error: p̂ = p (1 + error)), without and with Gaussian
# measurement noise of std 0.02 on every state component (m, rad, m/s, rad/s).
# 3 agents x 5 errors x 2 noise levels = 30 experiments of 20 runs x 600 s; about 10 min on 2
# idle cores (estimated from timed runs: docs/beyond-the-paper.md).
#   python -m predrl --config-dir sweeps --config-name robustness
#   python -m analysis results/robustness
# Results: <results_dir>/robustness/runs/...; rerunning the same command resumes.
defaults:
  - config
  - _self_

study: robustness
experiment:
  runs: 20
  t_final: 600.0       # [s]

hydra:
  mode: MULTIRUN       # no -m needed
  sweeper:
    params:
      agent: mpc,rql,sql
      agent.model.error: -0.2,-0.1,0,0.1,0.2
      noise.std: 0,0.02
