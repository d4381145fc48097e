# MPC: J = sum_{i=1..N} gamma^(i-1) rho(x_i, u_i)
name: mpc
# agent.solver, agent.warm_start, ...: the schema's defaults (predrl/experiment/config.py)
