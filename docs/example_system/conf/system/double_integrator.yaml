# @package _global_
# <your conf folder>/system/double_integrator.yaml (add the folder to hydra.searchpath)
system:
  name: double_integrator
  module: double_integrator.py   # an importable module path, or a .py file (relative: to the
  #                                directory the command runs in)
  params: {}
  action_bounds:
    - [-1.0, 1.0]                 # a [m/s^2]
  start:
    distance: 2.0                 # p0 = distance * cos(draw) [m]
  goal:
    tol: 0.05                     # |p| <= 0.05 m and |v| <= 0.05 m/s
cost:
  R: [1.0, 0.1, 0.01]             # over [p, v, a]
agent:
  initial_action: [0.0]
