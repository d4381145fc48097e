"""The parts every agent is composed of, built in and shared by all agents, so that no agent
needs code of its own in the compiled engine (docs/agents.md, "Agents as plugins").

**Actor objective: a stage table.** Every actor objective of predrl is a sum of quadratic forms
over the prediction x̂_1 = x_k, x̂_{i+1} = Φ(sδ, x̂_i, u_i), z_i = [x̂_i | u_i]:

    J(u_1..u_N) = Σ_{i=1..N} ( a_i ρ(z_i) + b_i Q̂(z_i) ),   ρ(z) = zᵀ diag(R) z,  Q̂(z) = ϑ·φ(z)

so an objective is its N × 2 table T = [a | b] of non-negative weights (`stages(N, γ)`): a_i
weighs the stage cost, b_i the critic. The engine builds P_i = a_i diag(R) + b_i P_Q (P_Q the
critic matrix of ϑ, zᵀ P_Q z = ϑ·φ(z)) after every critic update and minimises Σ z_iᵀ P_i z_i
with its exact adjoint gradient and Hessian, whatever the table.

**Critic: a feature mask.** Q̂(z) = ϑ·φ(z) with φ the quadratic monomials z_a z_b (a ≤ b, row
by row: NZ(NZ+1)/2 of them) and a mask saying which of them the critic has (`feature_mask`).
A masked feature is zero on every row of the TD least squares, so its weight stays 0. A
*state-value* critic V̂(x) = Q̂(x, 0) is the mask without the monomials that contain an action:
its TD rows are then φ(x_j, ·) of the state alone, and its term in the objective is V̂(x̂_i)
(the action of that stage does not enter J).
"""

from __future__ import annotations

from enum import Enum

import numpy as np


def discounts(n: int, gamma: float) -> np.ndarray:
    """γ^{i-1} for i = 1..n, as the engine always formed them (a running product)."""
    out = np.empty(n)
    g = 1.0
    for i in range(n):
        out[i] = g
        g *= gamma
    return out


def mpc_stages(N: int, gamma: float) -> np.ndarray:
    """MPC:  J = Σ_{i=1..N} γ^{i-1} ρ(x̂_i, u_i)."""
    T = np.zeros((N, 2))
    T[:, 0] = discounts(N, gamma)
    return T


def rql_stages(N: int, gamma: float) -> np.ndarray:
    """Roll-out Q-learning:  J = Σ_{i=1..N-1} γ^{i-1} ρ(x̂_i, u_i) + Q̂(x̂_N, u_N)
    (the critic term undiscounted, as in the paper)."""
    T = np.zeros((N, 2))
    T[:N - 1, 0] = discounts(N - 1, gamma)
    T[N - 1, 1] = 1.0
    return T


def sql_stages(N: int, gamma: float) -> np.ndarray:
    """Stacked Q-learning:  J = Σ_{i=1..N} Q̂(x̂_i, u_i) (no discount)."""
    T = np.zeros((N, 2))
    T[:, 1] = 1.0
    return T


def rpv_stages(N: int, gamma: float) -> np.ndarray:
    """Roll-out with a state value (regelum-control's `rpv_objective`):

        J = Σ_{i=1..N-1} γ^{i-1} ρ(x̂_i, u_i) + γ^{N-1} V̂(x̂_N)

    with a state-value critic V̂(x) = Q̂(x, 0): u_N does not enter J (the solver leaves it
    equal to u_{N-1}), so N predicted states cost N-1 actions; needs N >= 2."""
    T = np.zeros((N, 2))
    g = discounts(N, gamma)
    T[:N - 1, 0] = g[:N - 1]
    T[N - 1, 1] = g[N - 1]
    return T


class Objective(Enum):
    """The built-in actor objectives: each member's value is its stage table's function."""
    mpc = "mpc"
    rql = "rql"
    sql = "sql"
    rpv = "rpv"

    def stages(self, N: int, gamma: float) -> np.ndarray:
        return _STAGES[self](N, gamma)


_STAGES = {Objective.mpc: mpc_stages, Objective.rql: rql_stages, Objective.sql: sql_stages,
           Objective.rpv: rpv_stages}


class Features(Enum):
    """The built-in feature maps of the critic: full: every quadratic monomial z_a z_b, a ≤ b
    (the paper's vec(Δ_u(z ⊗ z))); diagonal: z_a² only ("quadratic without mixed terms", the
    paper's commented-out alternative; regelum-control's default critic model)."""
    full = "full"
    diagonal = "diagonal"


def monomials(nz: int) -> list[tuple[int, int]]:
    """The (a, b) of each quadratic feature z_a z_b, in the engine's order."""
    return [(a, b) for a in range(nz) for b in range(a, nz)]


def feature_mask(features: Features, value: bool, nx: int, nu: int) -> np.ndarray:
    """The critic's mask over the NZ(NZ+1)/2 quadratic monomials (1.0: the critic has it):
    `features`, and for a state-value critic (`value`) only monomials of the state."""
    pairs = monomials(nx + nu)
    keep = np.ones(len(pairs), dtype=bool)
    if features is Features.diagonal:
        keep &= np.array([a == b for a, b in pairs])
    if value:
        keep &= np.array([b < nx for a, b in pairs])
    return keep.astype(float)
