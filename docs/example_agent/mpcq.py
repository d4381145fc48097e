"""An agent from outside predrl (docs/agents.md, "Your own agent"): MPC with a learned
terminal critic,

    J = Σ_{i=1..N} γ^{i-1} ρ(x̂_i, u_i) + Q̂(x̂_N, u_N),

every predicted stage pays its stage cost, and the last one also the critic's estimate of the
cost to go after it. The critic is "quadratic without mixed terms": Q̂(z) = Σ_a ϑ_a z_a².

The module composes the engine's built-in parts, so it compiles nothing: `stages` is the
objective's table (per stage, the weight of the stage cost and of the critic) and FEATURES the
critic's feature map.
"""

import numpy as np

NAME = "mpcq"
FEATURES = "diagonal"  # "full" | "diagonal" | a function (nx, nu) -> 0/1 mask


def stages(N, gamma):
    """N × 2: [weight of ρ, weight of Q̂] at predicted stage i = 1..N."""
    table = np.zeros((N, 2))
    table[:, 0] = gamma ** np.arange(N)
    table[N - 1, 1] = 1.0
    return table
