"""Bending calibration against Euler-Bernoulli (paper eq. 7, Fig. 11a).

Reference: simply supported beam under a central point load,
w = F L^3 / (48 E I), I = pi d^4 / 64 (REFERENCES.md). Tolerance: 2 % on E
(the foundation issue's acceptance bound).
"""

import json

import pytest

from fiberdesign import Fiber
from fiberdesign.calibration import PAPER_MODULI, calibrate_bending, moduli_from_multipliers
from fiberdesign.cli import main

pytestmark = pytest.mark.engine

TOLERANCE = 0.02


def test_25_spheres_recover_every_target_modulus(tmp_path):
    result = calibrate_bending(Fiber(), PAPER_MODULI, spheres=(25,), folder=tmp_path)
    assert [p.target_modulus for p in result.points] == list(PAPER_MODULI)
    for point in result.points:
        assert abs(point.relative_error) <= TOLERANCE, point
        assert point.deflection > 0
    assert (tmp_path / "bend_n25_E3.7e+06" / "log.lammps").is_file()


@pytest.mark.parametrize("spheres", [5, 10])
def test_coarser_chains(spheres, tmp_path):
    """Odd counts load one middle sphere, even counts split the load over two."""
    result = calibrate_bending(Fiber(), [3.7e6], spheres=(spheres,), folder=tmp_path)
    assert abs(result.points[0].relative_error) <= TOLERANCE


def test_deflection_scales_inversely_with_stiffness(tmp_path):
    """Same load, twice the modulus: half the deflection (linear elasticity)."""
    from fiberdesign.calibration import bend_once

    soft = bend_once(Fiber(youngs_modulus=2e6, spheres=11), tmp_path / "soft")
    stiff = bend_once(Fiber(youngs_modulus=4e6, spheres=11), tmp_path / "stiff")
    # the test loads in proportion to E, so compare compliance w / F
    assert (soft.deflection / soft.load) / (stiff.deflection / stiff.load) == pytest.approx(2.0, rel=1e-3)


def test_bond_radius_multipliers_map_to_moduli():
    assert moduli_from_multipliers([0.5, 1.0], 100e6) == [100e6 * 0.5**4, 100e6]


def test_cli_json_table_and_png(tmp_path, capsys):
    code = main(["calibrate", "--moduli", "3.7MPa", "500 kPa", "--spheres", "5", "--out", str(tmp_path), "--json"])
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    assert [round(p["target_modulus"]) for p in data["points"]] == [3700000, 500000]
    assert data["max_abs_error"] <= TOLERANCE
    assert (tmp_path / "bending.png").stat().st_size > 10_000
    assert (tmp_path / "bending.csv").read_text().startswith("spheres,")


def test_cli_bad_input_is_one_line_and_exit_2(capsys):
    assert main(["calibrate", "--moduli", "-3", "--out", "/tmp/never"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("fiberdesign: error: --moduli must be ") and "\n" not in err


def test_a_softened_bond_shear_stays_within_the_bending_tolerance(tmp_path):
    """Numerics.bond_shear_softening 0.5 (the bond shear limit of the step 1.41x longer): the 10-sphere chain
    still bends as Euler-Bernoulli within the 2 % tolerance (measured -1.1 %), more compliant than at 1, and
    at 0.25 outside it (-3.3 %): the knob is a change of the chain's mechanics, measured here."""
    from fiberdesign import Scene
    from fiberdesign.calibration import bend_once

    fiber = Fiber()
    errors = {s: bend_once(fiber, tmp_path / f"s{s}", scene=Scene().replace(numerics__bond_shear_softening=s))
              .relative_error for s in (1.0, 0.5, 0.25)}
    assert abs(errors[0.5]) <= TOLERANCE and errors[0.5] < errors[1.0] - 0.005
    assert errors[0.25] < -TOLERANCE


def test_a_scaled_rotational_inertia_bends_the_same_at_its_longer_step(tmp_path):
    """Numerics.rotational_inertia 3 lengthens the step (the bond rotation limit x sqrt 3; the fast preset's
    numerics, 0.45 of the limits): the bending test gives the spheres that inertia, so it stays stable and a
    static deflection, which no inertia changes, stays within 0.1 % of the unscaled chain's. Before, the
    step was taken on the spheres' own inertia and the chain tore within 134 steps."""
    from fiberdesign import Scene
    from fiberdesign.calibration import bend_once

    base = Scene().replace(fiber__youngs_modulus=150e6, numerics__timestep_safety=0.45)  # calibrated: rotation sets dt
    plain = bend_once(base.fiber, tmp_path / "plain", scene=base)
    scaled = bend_once(base.fiber, tmp_path / "scaled", scene=base.replace(numerics__rotational_inertia=3.0))
    assert abs(scaled.relative_error) <= TOLERANCE
    assert scaled.deflection == pytest.approx(plain.deflection, rel=1e-3)
