# @package _global_
# The three-wheel kinematic robot (predrl/systems/kinematic.py): ENDI without its inertia,
# the action sets the speeds v, omega directly; the same starts and parking test as ENDI.
system:
  name: kinematic
  module: predrl.systems.kinematic
  params: {}
  action_bounds:            # v [m/s], omega [rad/s]
    - [-25.0, 25.0]
    - [-5.0, 5.0]
  start:
    radius: 5.0             # start circle [m]
  goal:
    radius: 0.5             # parked: |(x, y)| <= 0.5 m ...
    angle_deg: 5.0          # ... and |heading| <= 5 deg
cost:
  R: [1.0, 10.0, 1.0, 0.0, 0.0]             # over [x, y, alpha, v, omega]
agent:
  initial_action: [-2.5, -0.5]              # u_min / 10
