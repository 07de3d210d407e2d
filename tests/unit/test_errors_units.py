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


# Quantity text the on-disk factor path takes (a number times units) and text it leaves to pint's full parse.
PLAIN_TEXT = ["12 g/L", "12g/L", "1e-3 Pa*s", "2.5E+2 cP", "-3 mm", "15 kg/m**3", "15 kg*m**-3", "0.25in",
              "3.7 MPa", ".5 lb/gal", "12 g/L*2", "100 lb/gallon"]
OTHER_TEXT = ["(12) g/L", "12 g/L + 3 g/L", "0.35", "6/2 g/L"]


@pytest.mark.parametrize("text", PLAIN_TEXT + OTHER_TEXT)
def test_to_si_equals_pints_own_parse_to_the_last_bit(text):
    """Reference: pint's full parse, Quantity(text).to(SI) (the converter the factors come from): equal, not
    approximately equal, since a scene's hash is taken over its SI values."""
    from fiberdesign.units import SI_UNITS, registry

    kind = next(k for k in ("loading", "viscosity", "length", "pressure", "dimensionless")
                if registry().Quantity(text).check(registry().Quantity(1, SI_UNITS[k] or "").dimensionality))
    assert to_si(text, kind, "X.y") == float(registry().Quantity(text).to(SI_UNITS[kind]).magnitude)


def test_unit_factors_are_pints_kept_on_disk_and_a_damaged_file_is_ignored(tmp_path, monkeypatch):
    from fiberdesign.units import UnitFactors, registry

    monkeypatch.setenv("FIBERDESIGN_CACHE", str(tmp_path))
    factors = UnitFactors()
    assert factors.factor("cP", "Pa*s") == float(registry().Quantity(1.0, "cP").to("Pa*s").magnitude)
    (cache,) = tmp_path.glob("unit-factors-*.json")
    assert "cP -> Pa*s" in cache.read_text()
    again = UnitFactors()  # a new process reads the file
    again._load()
    assert again._factors == {"cP -> Pa*s": 0.001}
    cache.write_text("{not json")
    damaged = UnitFactors()
    assert damaged.factor("g/L", "kg/m**3") == float(registry().Quantity(1.0, "g/L").to("kg/m**3").magnitude)
    with pytest.raises(Exception):
        damaged.factor("cP", "m")  # another dimension: pint's error passes through, nothing is kept
    assert "cP -> m" not in cache.read_text()


def test_wrong_dimension_through_the_factor_path_is_still_one_clear_line():
    with pytest.raises(InputError, match=r"^X\.y must be a quantity convertible to Pa\*s; got '12 g/L'"):
        to_si("12 g/L", "viscosity", "X.y")
