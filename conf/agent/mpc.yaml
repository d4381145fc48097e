# MPC: J = sum_{i=1..N} gamma^(i-1) rho(x_i, u_i)
name: mpc
solver: fast          # fast (compiled, analytic gradient) | slsqp (scipy reference)
warm_start: true      # start from the previous plan shifted by one step
