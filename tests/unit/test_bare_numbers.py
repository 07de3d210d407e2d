"""One rule for bare numbers, the same in the CLI, the API and TOML (issue 25, item 1; fiberdesign.units).

A bare number is SI everywhere: ``--viscosity 0.06``, ``check_design(viscosity=0.06)`` and
``viscosity = 0.06`` in a scene file all mean 0.06 Pa s = 60 cP, and answer alike. A bare number more than
``UNIT_SLIP_FACTOR`` (10) times outside the range the program knows for it (a model's training range; the
paper's moduli for a calibration) is refused as a unit slip, with one line naming where it was written, its
SI reading and the range; written with its unit the same value is answered (with an extrapolation warning).
"""

import json

import pytest

from fiberdesign import check_design
from fiberdesign.cli import main
from fiberdesign.errors import InputError
from fiberdesign.units import UNIT_SLIP_FACTOR, is_bare_number, refuse_unit_slip, to_si

DESIGN = {"loading": "12 g/L", "rate": "0.8 kg/s"}


@pytest.mark.parametrize("value, bare", [(0.06, True), (60, True), ("0.06", True), (" 1e-3 ", True),
                                         ("60 cP", False), ("60cP", False), (True, False), ("fast", False)])
def test_what_counts_as_a_bare_number(value, bare):
    assert is_bare_number(value) is bare


def test_a_bare_number_is_si_as_a_float_and_as_text():
    assert to_si(0.06, "viscosity", "x") == to_si("0.06", "viscosity", "x") == pytest.approx(to_si("60 cP", "viscosity", "x"))
    assert to_si("12", "loading", "x") == 12.0  # kg/m³ (= g/L)
    with pytest.raises(InputError, match="x must be a finite number"):
        to_si("nan", "viscosity", "x")


def test_the_three_entry_points_answer_a_bare_si_value_alike(tmp_path, capsys):
    """Reference: the same design written with its unit ("60 cP"); the three must give its P exactly."""
    from fiberdesign.surrogate.model import resolve_fast

    with_unit = check_design(**DESIGN, viscosity="60 cP").probability
    assert check_design(**DESIGN, viscosity=0.06).probability == with_unit
    assert main(["check", "--loading", "12", "--rate", "0.8", "--viscosity", "0.06", "--exact", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["probability"] == pytest.approx(with_unit, abs=1e-12)
    base = resolve_fast(None).base
    scene = base.replace(operation__fiber_loading=12.0, operation__mass_flow_rate=0.8, fluid__viscosity=0.06,
                         operation__injection_time=base.operation.injection_time / 0.8)
    path = scene.to_toml(tmp_path / "mine.toml")
    assert "viscosity = 0.06" in path.read_text()  # the file holds the bare SI number
    assert main(["check", str(path), "--exact", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["probability"] == pytest.approx(with_unit, abs=1e-12)


SLIP = ("must be written with its unit (a bare number is SI: 60 Pa*s = 60000 cP, 200 x above the model's "
        "training range")


def test_a_bare_viscosity_meant_as_cp_is_refused_in_the_cli_the_api_and_toml(tmp_path, capsys):
    with pytest.raises(InputError) as caught:
        check_design(**DESIGN, viscosity=60)
    assert str(caught.value).startswith(f"viscosity {SLIP}")
    assert main(["check", "--loading", "12g/L", "--rate", "0.8kg/s", "--viscosity", "60"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"fiberdesign: error: --viscosity {SLIP}") and "\n" not in err
    assert "e.g. '60 cP' if cP was meant" in err
    path = tmp_path / "slip.toml"
    from fiberdesign.surrogate.model import resolve_fast

    resolve_fast(None).base.replace(fluid__viscosity=60.0).to_toml(path)
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"fiberdesign: error: fluid.viscosity in {path} {SLIP}") and "\n" not in err
    text = tmp_path / "slip_text.toml"  # a number written as a string is bare too
    text.write_text(path.read_text().replace("viscosity = 60.0\n", 'viscosity = "60"\n', 1))
    assert 'viscosity = "60"' in text.read_text()
    assert main(["check", str(text)]) == 2
    assert capsys.readouterr().err.strip().startswith(f"fiberdesign: error: fluid.viscosity in {text} {SLIP}")


def test_the_same_value_with_its_unit_is_answered_with_a_warning(capsys):
    result = check_design(**DESIGN, viscosity="60 Pa*s")
    assert any("outside the training range" in w for w in result.warnings)
    assert main(["envelope", "--fix", "viscosity=60", "--out", "never"]) == 2
    assert f"--fix viscosity {SLIP}" in capsys.readouterr().err


@pytest.mark.parametrize("si, refused", [(1.0, False), (10.0 * 0.999, False), (10.0 * 1.001, True),
                                         (0.01 / UNIT_SLIP_FACTOR * 1.001, False),
                                         (0.01 / UNIT_SLIP_FACTOR * 0.999, True)])
def test_the_slip_limit_is_ten_times_the_known_range(si, refused):
    """Known range 0.01-1 (SI): bare values in [0.001, 10] pass, beyond are refused; text with a unit never."""
    known = (0.01, 1.0)
    if refused:
        with pytest.raises(InputError, match="written with its unit"):
            refuse_unit_slip(si, si, known, "x", "Pa*s", "cP", "the range")
    else:
        refuse_unit_slip(si, si, known, "x", "Pa*s", "cP", "the range")
    refuse_unit_slip(f"{si} Pa*s", si, known, "x", "Pa*s", "cP", "the range")


def test_a_bare_modulus_is_pa_and_one_meant_as_mpa_is_refused(capsys):
    from fiberdesign.cli import parse_moduli

    assert parse_moduli(["3.7e6", "3.7MPa", "500 kPa"]) == [3.7e6, 3.7e6, 5e5]
    assert main(["calibrate", "--moduli", "3.7", "--out", "never"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("fiberdesign: error: --moduli must be written with its unit (a bare number is SI: "
                          "3.7 Pa = 3.7e-06 MPa") and "the paper's fiber moduli 0.5 MPa - 50 MPa" in err
