# The sampling-time study on a wider range (docs/beyond-the-paper.md): δ log-spaced from the
# paper's 0.001 to 0.2 s (1-2-5 steps), s = 2, N = 5, so the prediction time T = N s δ runs
# from 0.01 to 2 s, well past the paper's largest 0.2 s, where the Euler prediction over s δ
# is coarse and the held action long. 3 agents x 8 values = 24 experiments of 20 runs x 600 s;
# about 13 min on 2 idle cores (estimated from timed runs: docs/beyond-the-paper.md).
#   python -m predrl --config-dir sweeps --config-name sampling-wide
#   python -m analysis results/sampling-wide
# Results: <results_dir>/sampling-wide/runs/...; rerunning the same command resumes.
defaults:
  - config
  - _self_

study: sampling-wide
experiment:
  runs: 20
  t_final: 600.0       # [s]

hydra:
  mode: MULTIRUN       # no -m needed
  sweeper:
    params:
      agent: mpc,rql,sql
      sampling_time: 0.001,0.002,0.005,0.01,0.02,0.05,0.1,0.2
