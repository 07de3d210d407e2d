"""fiberdesign: fiber-based acid diversion design.

Flexible fibers as bonded-sphere chains in LAMMPS, moving through a pipe that
narrows from 1 in to 0.25 in; a bridging surrogate trained on simulation
campaigns. ``import fiberdesign`` is cheap: LAMMPS and FiPy load only when a
run starts.
"""

from .errors import EngineError, FiberDesignError, InputError, SimulationUnstable
from .scene import Fiber, Fluid, Geometry, Numerics, Operation, Scene
from .version import __version__

__all__ = [
    "Fiber", "Fluid", "Geometry", "Numerics", "Operation", "Scene",
    "FiberDesignError", "InputError", "EngineError", "SimulationUnstable",
    "calibrate_bending", "simulate", "envelope", "check_design", "__version__",
]


def calibrate_bending(*args, **kwargs):
    """Three-point bending calibration; see :func:`fiberdesign.calibration.calibrate_bending`."""
    from .calibration import calibrate_bending as _calibrate

    return _calibrate(*args, **kwargs)


def simulate(*args, **kwargs):
    """A bridging run of a scene; see :func:`fiberdesign.run.simulate` (returns a RunResult)."""
    from .run import simulate as _simulate

    return _simulate(*args, **kwargs)


def check_design(model=None, units: str = "lab", **values):
    """Will this design bridge? ``check_design(loading="12 g/L", rate="0.8 kg/s", viscosity="60 cP")``.

    Values by design variable (``fiberdesign.surrogate.variables.VARIABLES``), with units or SI; the others take the
    model's base scene. ``model``: a model file (default: the shipped one) or a loaded Surrogate; ``units``:
    "lab" or "field", the units its text shows (``surrogate.variables.Display``). Returns a
    :class:`fiberdesign.surrogate.envelope.DesignCheck` (probability, verdict, least loading for P >= 0.9, nearest
    runs, warnings).
    """
    from fiberdesign.surrogate.envelope import check_design as _check
    from fiberdesign.surrogate.model import Surrogate, resolve_model
    from fiberdesign.surrogate.variables import Display, refuse_unit_slips, si_values

    surrogate = model if isinstance(model, Surrogate) else resolve_model(model)
    density = surrogate.base.fluid.density  # a volume rate ("10 bpm") is of the model's fluid
    si = si_values(values, "check_design", density)
    refuse_unit_slips(values, surrogate.ranges)  # a bare number is SI (fiberdesign.units)
    return _check(surrogate, si, runs=surrogate.run_columns, display=Display(units, density))


def envelope(x: str = "loading", y: str = "rate", model=None, n: int = 100, out=None, units: str = "lab",
             entrances: int | None = None, at_least: int | None = None, **fixed):
    """Bridging envelope over ``x`` and ``y``: ``envelope("loading", "rate", viscosity="60 cP")``.

    Returns a :class:`fiberdesign.surrogate.envelope.Envelope` (grid, probabilities, the p = 0.5 boundary); with
    ``out`` also writes ``envelope.png`` and ``boundary.csv`` there, in ``units`` ("lab" or "field"). With
    ``entrances``, a stage split evenly over them (the rate the stage's; ``at_least``: P that at least that many
    bridge), as ``fiberdesign envelope --entrances N --at-least K``.
    """
    from fiberdesign.surrogate.envelope import envelope as _envelope
    from fiberdesign.surrogate.envelope import write_envelope
    from fiberdesign.surrogate.model import Surrogate, resolve_model
    from fiberdesign.surrogate.stage import even_stage, slip_checked
    from fiberdesign.surrogate.variables import Display, refuse_unit_slips, si_values

    surrogate = model if isinstance(model, Surrogate) else resolve_model(model)
    density = surrogate.base.fluid.density
    si = si_values(fixed, "envelope", density)
    stage = even_stage(entrances, at_least)
    refuse_unit_slips(slip_checked(fixed, stage), surrogate.ranges)
    env = _envelope(surrogate, x, y, si, n=n, display=Display(units, density), stage=stage)
    if out is not None:
        write_envelope(env, out, runs=surrogate.run_columns)
    return env
