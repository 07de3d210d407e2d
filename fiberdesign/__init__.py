"""fiberdesign: fiber-based acid diversion design.

Flexible fibers as bonded-sphere chains in LAMMPS, moving through a pipe that
narrows from 1 in to 0.25 in; a bridging surrogate trained on simulation
campaigns. ``import fiberdesign`` is cheap: LAMMPS and FiPy load only when a
run starts.
"""

from .errors import EngineError, FiberDesignError, InputError, SimulationUnstable
from .scene import Fiber, Fluid, Geometry, Numerics, Operation, Scene

__version__ = "0.1.0"

__all__ = [
    "Fiber", "Fluid", "Geometry", "Numerics", "Operation", "Scene",
    "FiberDesignError", "InputError", "EngineError", "SimulationUnstable",
    "calibrate_bending", "simulate", "__version__",
]


def calibrate_bending(*args, **kwargs):
    """Three-point bending calibration; see :func:`fiberdesign.calibration.calibrate_bending`."""
    from .calibration import calibrate_bending as _calibrate

    return _calibrate(*args, **kwargs)


def simulate(*args, **kwargs):
    """A bridging run of a scene; see :func:`fiberdesign.run.simulate` (returns a RunResult)."""
    from .run import simulate as _simulate

    return _simulate(*args, **kwargs)
