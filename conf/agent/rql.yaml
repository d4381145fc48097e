# roll-out Q-learning: J = sum_{i=1..N-1} gamma^(i-1) rho(x_i, u_i) + Q(x_N, u_N)
name: rql
solver: fast          # fast (compiled, analytic gradient) | slsqp (scipy reference)
warm_start: true      # start from the previous plan shifted by one step
