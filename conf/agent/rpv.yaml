# roll-out with a state value (regelum-control's RPV):
# J = sum_{i=1..N-1} gamma^(i-1) rho(x_i, u_i) + gamma^(N-1) V(x_N), V(x) = sum_a w_a x_a^2
name: rpv
