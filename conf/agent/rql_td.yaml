# roll-out Q-learning with a 3-step TD critic: J as rql,
# e_j = w.phi_{j-3} - gamma^3 w_prev.phi_j - (rho_{j-3} + gamma rho_{j-2} + gamma^2 rho_{j-1})
name: rql_td
critic:
  td_n: 3
# agent.solver, agent.warm_start, ...: the schema's defaults (predrl/experiment/config.py)
