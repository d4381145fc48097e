# stacked Q-learning: J = sum_{i=1..N} Q(x_i, u_i)
name: sql
# agent.solver, agent.warm_start, ...: the schema's defaults (predrl/experiment/config.py)
