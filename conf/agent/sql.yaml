# stacked Q-learning: J = sum_{i=1..N} Q(x_i, u_i)
name: sql
solver: fast          # fast (compiled, analytic gradient) | slsqp (scipy reference)
warm_start: true      # start from the previous plan shifted by one step
