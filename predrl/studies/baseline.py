"""The paper's design, in one place: the three agents, the actor's two solvers, and the baseline
point (δ, s, N) through which each study varies one hyper-parameter.

Standard library only: the config schema (`predrl.experiment.config`), the CLI tools
(`predrl.studies.ablation`, `predrl.tools.bench`), the run-file format (`predrl.store.runformat`)
and the analysis import it without
loading the engine or Hydra.
"""

AGENTS = ("mpc", "rql", "sql")  # agent.name; also the order agents are listed and drawn in
SOLVERS = ("fast", "slsqp")  # agent.solver: the compiled solver | scipy's SLSQP reference
# the paper's baseline: sampling time δ [s], step multiplier s, horizon N
BASELINE = {"sampling_time": 0.01, "step_multiplier": 2.0, "horizon": 5}
HP_KEYS = tuple(BASELINE)  # the three hyper-parameters the studies sweep
