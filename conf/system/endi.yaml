# @package _global_
# ENDI, the paper's system (predrl/systems/endi.py): a mobile robot pushed by a force F and
# turned by a torque M; runs start on a 5 m circle heading away and park at the origin.
system:
  name: endi
  module: predrl.systems.endi
  params:
    mass: 10.0              # m [kg]
    inertia: 1.0            # I [kg m^2]
  action_bounds:            # F [N], M [N m]
    - [-300.0, 300.0]
    - [-100.0, 100.0]
  start:
    radius: 5.0             # start circle [m]
  goal:
    radius: 0.5             # parked: |(x, y)| <= 0.5 m ...
    angle_deg: 5.0          # ... and |heading| <= 5 deg
cost:
  R: [1.0, 10.0, 1.0, 0.0, 0.0, 0.0, 0.0]   # over [x, y, alpha, v, omega, F, M]
agent:
  initial_action: [-30.0, -10.0]            # u_min / 10
