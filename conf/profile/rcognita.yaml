# @package _global_
# rcognita's behaviour, the framework the paper was run in (its ENDI preset with the paper's
# critic stack 50 and buffer 200), switch by switch; read in its code (README, "Reproduction
# choices", and ../shared/REFERENCE.md). Any key can still be overridden after it.
profile: rcognita
agent:
  solver: slsqp             # scipy SLSQP ...
  warm_start: false         # ... from u_min/10 at every step
  max_iter: 300
  fallback: false           # its result is applied whatever it is
  predictor_start: stale    # the prediction steps from the state one integrator step old
  slsqp:
    gradient: numerical     # scipy's finite differences
    variables: physical     # F, M in N, N m
    ftol: 1.0e-7            # minimize(..., tol=1e-7)
  critic:
    optimizer: slsqp        # SLSQP on the TD cost ...
    slsqp:
      restart: initial      # ... from the initial weights at every update
      tol: 1.0e-7
      max_iter: 200
      gradient: numerical
    weight_min: 0.0         # each weight boxed to [0, 1e3]
    weight_max: 1000.0
    ridge: 0.0
    psd_projection: false
    data: oldest            # rows 0..49 of a zero-initialised 200-row buffer
    buffer_size: 50
    buffer_rows: 200
    pair: previous_action   # it pushes (current observation, previous action)
plant:
  integrator: rk45          # scipy RK45, rtol 1e-3, atol 1e-5, max step delta/2, first 1e-6
  clock: rcognita           # a sample when t - clock >= delta on the integrator's grid
  cost: integrator          # rho * delta added after every integrator step
