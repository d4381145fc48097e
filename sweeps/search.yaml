# Search instead of grid (docs/search.md): Hydra's Optuna sweeper looks for the (delta, s, N)
# of lowest median total cost for one agent, here over the paper's ranges: delta one of the
# sampling study's values, s an integer in 1..6, N an integer in 1..10 (both ends included).
# One search per agent (the agent is not searched over):
#   python -m predrl --config-name search agent=rql
#   python -m predrl --config-name search agent=rql experiment.runs=3 experiment.t_final=5 \
#       hydra.sweeper.n_trials=8 study=search-quick
# Each trial is one experiment (experiment.runs runs), stored like any other under
# <results_dir>/search/runs/...: a trial at a (delta, s, N) already computed with the same
# config (in this study, or in another study under results_dir: runner.share_runs) reuses the
# stored runs. The best trial: <results_dir>/search/hydra/<time>/optimization_results.yaml.
defaults:
  - config
  - override hydra/sweeper: optuna
  - override hydra/sweeper/sampler: tpe
  - _self_

study: search
experiment:
  runs: 30
  t_final: 600.0       # [s]
runner:
  objective: median_cost   # what the task returns and the sweeper minimises

hydra:
  mode: MULTIRUN       # no -m needed
  sweeper:
    direction: minimize
    n_trials: 30
    n_jobs: 1          # trials one after the other, each told to the sampler before the next
    sampler:
      seed: 123        # a fixed seed: the same search proposes the same trials
    params:
      sampling_time: choice(0.001, 0.005, 0.01, 0.015, 0.02)
      step_multiplier: int(interval(1, 6))
      horizon: int(interval(1, 10))
