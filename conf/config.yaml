# predrl: one experiment = experiment.runs closed-loop parking runs of one configuration.
# The schema (types, defaults, meaning) is predrl/experiment/config.py; docs/configuration.md
# lists every key.
defaults:
  - predrl_schema
  - system: endi       # endi | kinematic | pendulum | your own (conf/system/)
  - agent: mpc
  - profile: paper     # paper | rcognita: the reproduction switches (conf/profile/)
  - _self_

# sampling_time (delta [s]: the action is held on [k delta, (k+1) delta)), step_multiplier
# (s: the predictor steps by s * delta) and horizon (N: actions optimized per control step)
# default to the paper's baseline, set in one place: BASELINE in predrl/studies/baseline.py.

# study (default: results go to <results_dir>/default/) and results_dir (default: results):
# the schema's defaults

hydra:
  job:
    name: predrl        # Hydra's log file <output dir>/predrl.log and the SLURM job name
    chdir: false
  run:
    dir: ${results_dir}/${study}/hydra/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: ${results_dir}/${study}/hydra/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
