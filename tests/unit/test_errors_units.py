"""Error messages and unit conversion at the edges."""

import pytest

from fiberdesign.errors import FiberDesignError, InputError, SimulationUnstable
from fiberdesign.units import format_si, to_si


def test_input_error_template():
    err = InputError("Fluid.viscosity", "a finite number > 0", -1.0)
    assert str(err) == "Fluid.viscosity must be a finite number > 0; got -1.0"
    assert isinstance(err, ValueError) and isinstance(err, FiberDesignError)


def test_unstable_names_step_cause_and_remedy():
    err = SimulationUnstable(120, "NaN velocities", "reduce the time step", "/x/log.lammps")
    text = str(err)
    assert "step 120" in text and "NaN velocities" in text and "reduce the time step" in text and "/x/log" in text


@pytest.mark.parametrize("value, kind, si", [("60 cP", "viscosity", 0.06), ("15 g/L", "loading", 15.0),
                                             ("0.25 in", "length", 0.00635), (2.5, "length", 2.5),
                                             ("1 kg/s", "mass_flow_rate", 1.0), ("0.35", "dimensionless", 0.35)])
def test_to_si(value, kind, si):
    assert to_si(value, kind, "X.y") == pytest.approx(si)


@pytest.mark.parametrize("value", ["fast", "3 parsecs", True, None, [1]])
def test_to_si_refuses_nonsense(value):
    with pytest.raises(InputError, match=r"^X\.y must be "):
        to_si(value, "viscosity", "X.y")


def test_format_si():
    assert format_si(0.06, "Pa*s", "cP") == "60 cP"
