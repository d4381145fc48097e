# CALF, the critic as a Lyapunov function (regelum-control's CALFScenario): the actor is RPV,
# J = sum_{i=1..N-1} gamma^(i-1) rho(x_i, u_i) + gamma^(N-1) V(x_N), V(x) = sum_a w_a x_a^2,
# with the critic solved under the certificate lb * sum_window |x_j|^2 <= V(x_k) <= V(x_good)
# - delta * nu; where it fails, the system's nominal policy acts (pendulum, kinematic; not endi)
name: calf
critic:
  weight_min: 0.0
  buffer_size: 10
  ridge: 1e-3
calf:
  decay: 1e-3
  lower_bound: 1e-3
  norm_threshold: 0.0
