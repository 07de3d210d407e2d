"""Oilfield units (issue 25): what each input parses to, in SI, and volume rates through the fluid's density.

References for the factors: 1 US gallon = 3.785411784 L exactly; 1 oil barrel = 42 US gal; 1 lb =
0.45359237 kg exactly; in the oilfield "M" is a thousand (Mgal = 1 000 gal) and "ppt" is lb per 1 000 gal.
"""

import pytest

from fiberdesign.errors import InputError
from fiberdesign.scene import Operation, Scene
from fiberdesign.units import is_volume_rate, mass_rate_to_si, to_si

GALLON = 3.785411784e-3  # m³
POUND = 0.45359237  # kg

UNIT_TABLE = [  # (input, kind, SI value): the must-show's table
    ("100 lb/Mgal", "loading", 100 * POUND / (1000 * GALLON)),  # 11.98 g/L
    ("100 ppt", "loading", 100 * POUND / (1000 * GALLON)),
    ("40 lb/Mgal", "loading", 40 * POUND / (1000 * GALLON)),
    ("1 ppg", "density", POUND / GALLON),  # 119.8 kg/m³
    ("7.7 ppg", "density", 7.7 * POUND / GALLON),  # a 923 kg/m³ acid
    ("1 bbl", "volume", 42 * GALLON),  # 0.159 m³, not pint's 31.5-gallon barrel
    ("10 Mgal", "volume", 10 * 1000 * GALLON),
    ("10 bbl/min", "volume_flow_rate", 10 * 42 * GALLON / 60),
    ("10 bpm", "volume_flow_rate", 10 * 42 * GALLON / 60),
    ("300 gpm", "volume_flow_rate", 300 * GALLON / 60),
    ("60 cP", "viscosity", 0.06),
    ("0.25 in", "length", 0.00635),
    ("0.40 in", "length", 0.01016),
    ("100 lb/min", "mass_flow_rate", 100 * POUND / 60),
]


@pytest.mark.parametrize("text, kind, si", UNIT_TABLE)
def test_each_oilfield_unit_parses_to_its_conventional_si_value(text, kind, si):
    assert to_si(text, kind, "x") == pytest.approx(si, rel=1e-12)


def test_the_two_figures_the_issue_names():
    assert to_si("100 lb/Mgal", "loading", "x") == pytest.approx(11.98, abs=0.005)  # kg/m³ = g/L
    assert mass_rate_to_si("10 bbl/min", 923.0, "x") == pytest.approx(24.5, abs=0.05)  # kg/s


def test_a_volume_rate_takes_the_fluid_density_and_a_mass_rate_or_bare_number_does_not():
    assert mass_rate_to_si("10 bpm", 923.0, "x") == pytest.approx(10 * 42 * GALLON / 60 * 923.0, rel=1e-12)
    assert mass_rate_to_si("0.8 kg/s", 923.0, "x") == 0.8 and mass_rate_to_si(0.8, None, "x") == 0.8
    assert is_volume_rate("10 bpm") and is_volume_rate("1 m**3/s")
    assert not is_volume_rate("0.8 kg/s") and not is_volume_rate(0.8) and not is_volume_rate("fast")
    with pytest.raises(InputError, match="--rate must be a mass rate here .*density.*got '10 bpm'"):
        mass_rate_to_si("10 bpm", None, "--rate")
    with pytest.raises(InputError, match="--rate must be a mass rate .* or a volume rate .*got '3 m'"):
        mass_rate_to_si("3 m", 923.0, "--rate")


def test_a_scene_converts_a_volume_rate_with_its_own_fluid_in_toml_and_replace(tmp_path):
    path = tmp_path / "scene.toml"
    path.write_text('[operation]\nmass_flow_rate = "10 bbl/min"\n[fluid]\ndensity = "7.7 ppg"\n')
    scene = Scene.from_toml(path)
    assert scene.operation.mass_flow_rate == pytest.approx(10 * 42 * GALLON / 60 * 7.7 * POUND / GALLON, rel=1e-12)
    replaced = Scene().replace(operation__mass_flow_rate="12 gpm", fluid__density=1000.0)
    assert replaced.operation.mass_flow_rate == pytest.approx(12 * GALLON / 60 * 1000.0, rel=1e-12)
    assert Scene().replace(operation__mass_flow_rate="12 gpm").operation.mass_flow_rate == pytest.approx(
        12 * GALLON / 60 * Scene().fluid.density, rel=1e-12)
    with pytest.raises(InputError, match="Operation.mass_flow_rate must be a mass rate here"):
        Operation(mass_flow_rate="12 gpm")  # alone, a part has no fluid to convert with


def test_check_design_takes_a_volume_rate_of_the_models_fluid():
    import fiberdesign
    from fiberdesign.surrogate.model import base_density, resolve_model

    density = resolve_model(None).base.fluid.density  # the shipped model's base scene: the Table 4 acid
    assert base_density(None) == density == 923.0
    by_volume = fiberdesign.check_design(loading="100 ppt", rate="12 gpm", viscosity="60 cP")
    assert by_volume.values["rate"] == pytest.approx(12 * GALLON / 60 * density, rel=1e-12)
    assert by_volume.values["loading"] == pytest.approx(100 * POUND / (1000 * GALLON), rel=1e-12)
    by_mass = fiberdesign.check_design(loading=by_volume.values["loading"], rate=by_volume.values["rate"],
                                       viscosity="60 cP")
    assert by_volume.probability == by_mass.probability


def test_check_and_envelope_from_the_cli_take_field_units(capsys, tmp_path):
    import json

    from fiberdesign.cli import main

    assert main(["check", "--loading", "100ppt", "--rate", "12gpm", "--viscosity", "60cP", "--json"]) == 0
    answer = json.loads(capsys.readouterr().out)
    rate = to_si(answer["values"]["rate"], "mass_flow_rate", "rate")  # printed to 6 digits
    assert rate == pytest.approx(12 * GALLON / 60 * 923.0, rel=1e-6)
    assert main(["check", "--loading", "12g/L", "--rate", "10bpm", "--viscosity", "60cP"]) != 0  # 24.5 kg/s:
    assert "turbulent" in capsys.readouterr().err  # beyond the laminar flow model, refused
    out = tmp_path / "envelope"
    assert main(["envelope", "--fix", "viscosity=60cP", "--fix", "rate=12gpm", "--x", "loading", "--y",
                 "stiffness", "--n", "5", "--out", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["fixed"]["rate"] == pytest.approx(12 * GALLON / 60 * 923.0)


def test_output_in_field_units_shows_the_same_answer_in_ppt_psi_and_bpm(tmp_path, capsys):
    """`--units field`: the same P as lab units; each value is its SI value converted (ppt = lb/1000 gal,
    psi = 6894.757 Pa, bpm = 42 gal/min of the model's fluid, Q = m_dot / rho); the envelope's boundary is
    the lab one in those units."""
    import csv
    import json

    from fiberdesign.cli import main
    from fiberdesign.surrogate.model import resolve_fast

    density = resolve_fast(None).base.fluid.density
    design = ["check", "--loading", "100ppt", "--rate", "0.3bpm", "--viscosity", "60cP", "--json"]
    assert main(design) == 0
    lab = json.loads(capsys.readouterr().out)
    assert main(design + ["--units", "field"]) == 0
    field = json.loads(capsys.readouterr().out)
    assert field["probability"] == lab["probability"] and field["units"] == "field"
    assert field["values"]["loading"] == "100 ppt" and field["values"]["rate"] == "0.3 bpm"
    assert lab["values"]["loading"] == f"{100 * POUND / (1000 * GALLON):.6g} g/L"
    assert lab["values"]["rate"] == f"{0.3 * 42 * GALLON / 60 * density:.6g} kg/s"
    assert field["values"]["stiffness"] == f"{float(lab['values']['stiffness'].split()[0]) * 1e6 / 6894.757293168:.6g} psi"
    from fiberdesign import check_design, envelope

    api = check_design(loading="100ppt", rate="0.3bpm", viscosity="60cP", units="field").as_dict()
    # the API answers from the model, the CLI from its fast table (within the 7e-7 the table prints)
    assert api["values"] == field["values"] and api["probability"] == pytest.approx(field["probability"], abs=1e-6)
    assert envelope(viscosity="60cP", n=5, units="field").boundary_columns == ["segment", "loading_ppt", "rate_bpm"]
    assert main(design[:-1] + ["--units", "field"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("at loading 100 ppt, stiffness ") and ", rate 0.3 bpm, viscosity 60 cP" in text
    rows = {}
    for units in ("lab", "field"):
        assert main(["envelope", "--fix", "viscosity=60cP", "--n", "20", "--units", units, "--out",
                     str(tmp_path / units), "--json"]) == 0
        capsys.readouterr()
        with open(tmp_path / units / "boundary.csv") as handle:
            rows[units] = list(csv.DictReader(handle))
    assert list(rows["field"][0]) == ["segment", "loading_ppt", "rate_bpm"]
    assert len(rows["field"]) == len(rows["lab"]) > 0
    for a, b in zip(rows["lab"], rows["field"]):
        assert float(b["loading_ppt"]) == pytest.approx(float(a["loading_g_per_L"]) * 1000 * GALLON / POUND, rel=1e-9)
        assert float(b["rate_bpm"]) == pytest.approx(float(a["rate_kg_per_s"]) / density * 60 / (42 * GALLON), rel=1e-9)
