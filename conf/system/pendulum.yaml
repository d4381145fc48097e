# @package _global_
# The inverted pendulum (predrl/systems/pendulum.py): theta = 0 upright, torque u; runs start
# at rest at a seeded angle in (-pi, pi] and must come to rest upright.
system:
  name: pendulum
  module: predrl.systems.pendulum
  params:
    mass: 1.0               # m [kg]
    gravity: 9.8            # g [m/s^2]
    length: 1.0             # l [m]
  action_bounds:            # u [N m]
    - [-20.0, 20.0]
  start: {}
  goal:
    angle_deg: 5.0          # upright: |wrap(theta)| <= 5 deg ...
    rate: 0.1               # ... and |omega| <= 0.1 rad/s
cost:
  R: [10.0, 1.0, 0.001]                     # over [theta, omega, u]: a small torque weight
  #                                           (0.01 leaves MPC holding u = m g l sin theta off
  #                                           upright, a local minimum of its 0.1 s horizon)
agent:
  initial_action: [0.0]
