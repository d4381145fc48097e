"""The system the engine's modules are compiled for when imported as `predrl.engine.*`: ENDI,
the paper's. Another system gets its own compiled copy of the engine (`engine.binding`), in
which this module is replaced by that system's (its names: `binding.REQUIRED`, and the
optional ones of `binding.OPTIONAL`)."""

from predrl.engine.binding import no_nominal as _no_nominal
from predrl.systems import endi as _endi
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

# optional (binding.OPTIONAL): ENDI has no nominal policy, so the CALF agent is refused on it
HAS_NOMINAL = getattr(_endi, "HAS_NOMINAL", False)
nominal_policy = getattr(_endi, "nominal_policy", _no_nominal)
