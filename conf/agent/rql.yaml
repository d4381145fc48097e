# roll-out Q-learning: J = sum_{i=1..N-1} gamma^(i-1) rho(x_i, u_i) + Q(x_N, u_N)
name: rql
# agent.solver, agent.warm_start, ...: the schema's defaults (predrl/experiment/config.py)
