# SLURM through hydra-submitit-launcher: one experiment per SLURM job (array task), its runs
# spread over the job's cores by the runner (joblib). Example:
#   python -m predrl --config-dir sweeps --config-name horizon \
#       hydra/launcher=slurm hydra.launcher.partition=<partition> runner.n_jobs=-1
# runner.n_jobs=-1 uses exactly the CPUs SLURM gave the job (cpus_per_task).
defaults:
  - submitit_slurm

partition: null         # null: the cluster's default partition
cpus_per_task: 2        # cores per experiment
tasks_per_node: 1       # one Python process per experiment
nodes: 1
mem_gb: 4
timeout_min: 720        # per experiment; the slowest full-size ones (small delta, RL agents)
                        # need hours on 2 cores, see README "Running sweeps"
array_parallelism: 64   # experiments running at the same time
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
