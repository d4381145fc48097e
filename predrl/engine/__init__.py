"""The compiled engine of predrl, one module per concern of the paper's framework:

- `model`: ENDI dynamics, the exact sample-and-hold plant, the predictor Φ (Euler, RK4) with
  its Jacobian, goal test, status codes, `PlantSettings`;
- `objective`: the stage cost ρ, the stage matrices P_i of an agent's stage table
  (`predrl.agents.parts`), the actor objective with its adjoint gradient;
- `linalg`: Cholesky, the box-constrained QP;
- `critic`: features φ, critic matrix, `td_error`, `critic_cost`, the TD least squares,
  spectrum projection, per-step update, `CriticSettings` (with the agent's feature mask) and
  its run state `CriticWork`;
- `critic_variants`: rcognita's critic (the reproduction switches), `critic_refit`;
- `actor`: the fast solver (box SQP), the SLSQP reference, one actor update, the solver /
  predictor codes, `ActorSettings` (with the agent's stage table) and its workspace
  `ActorWork`;
- `calf`: the CALF agent's own state, its certified critic solve and nominal-policy fallback;
- `loop`: the closed loop `episode`, `RunSettings`, `EpisodeResult`, `EpisodeStats`;
- `fingerprint`: the hash of the engine's code, which keys numba's cache folder.

Compiled functions take these records whole (settings, then workspace), e.g.
`actor_step(x, xp, plan, actor, work, tally)`, `critic_update(k, critic, work, gamma)`; a new
setting is a new field of its record. `episode` and `solve_fast` stay one function each, for
speed (measured in their docstrings).

numba's on-disk cache does not notice changes in other modules whose functions a cached one
inlined, so the cache folder is one per engine fingerprint, set here before any compiled module
is imported (`fingerprint.cache_dir`; base folder from $PREDRL_NUMBA_CACHE).
"""

import numba

from predrl.engine.fingerprint import cache_dir

numba.config.CACHE_DIR = str(cache_dir())
