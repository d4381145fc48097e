"""The system the engine's modules are compiled for when imported as `predrl.engine.*`: ENDI,
the paper's. Another system gets its own compiled copy of the engine (`engine.binding`), in
which this module is replaced by that system's (its names: `binding.REQUIRED`)."""

from predrl.systems.endi import (  # noqa: F401
    ACTION_NAMES,
    HAS_CURVATURE,
    NAME,
    NU,
    NX,
    STATE_NAMES,
    dynamics,
    euler_curvature,
    goal,
    jacobian,
    plant_step,
    runaway,
)
