# Solver sensitivity (reduced horizon study): the same runs under the compiled solver and the
# scipy SLSQP reference, each warm-started and cold-started (from u_min/10 at every step, as the
# paper's framework did). The analysis treats each solver/warm-start pair as a variant.
#   python -m predrl --config-dir sweeps --config-name sensitivity
defaults:
  - config
  - _self_

study: sensitivity
# the hyper-parameters not swept stay at the baseline (predrl/studies/baseline.py)
experiment:
  runs: 5
  t_final: 30.0        # [s]

hydra:
  mode: MULTIRUN       # no -m needed
  sweeper:
    params:
      agent: mpc,rql,sql
      horizon: range(1,11)
      agent.solver: fast,slsqp
      agent.warm_start: true,false
