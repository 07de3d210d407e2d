"""fiberdesign.flowfield.solve: cache, Stokes scaling, regime warning, failures, storage, CLI."""

import json
import warnings

import numpy as np
import pytest

from fiberdesign import flowfield
from fiberdesign import Fluid, Geometry, InputError
from fiberdesign.cli import main
from fiberdesign.flowfield.field import FlowField
from fiberdesign.flowfield.grid import GridSpec, grid_faces
from fiberdesign.flowfield.solver import FlowSolveError, solve_pipe_flow

COARSE = GridSpec()  # 2760 cells: half the default in each direction
GEOMETRY = Geometry()


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FIBERDESIGN_CACHE", str(tmp_path / "cache"))


def _dp_over_mu_q(mu, rate, grid=COARSE):
    fluid = Fluid(viscosity=mu)
    field = flowfield.solve(GEOMETRY, fluid, rate, resolution=grid, cache=False)
    return field, field.pressure_drop / (mu * rate / fluid.density)


def test_stokes_scaling_of_navier_stokes_solves():
    """Reference: Stokes flow, dp = mu Q k(geometry). Tolerance 0.5 % over a decade of mu and Q.

    These are full Navier-Stokes solves (throat Re 0.02-0.2 is above the
    reuse threshold only when forced); STOKES_REYNOLDS is set so that the
    reused Stokes field stays within the same tolerance.
    """
    from fiberdesign.flowfield import api

    values = []
    old = api.STOKES_REYNOLDS
    api.STOKES_REYNOLDS = 0.0  # force real solves with inertia
    try:
        for mu, rate in [(1.0, 1e-4), (1.0, 1e-3), (0.1, 1e-5), (0.1, 1e-4)]:
            field, k = _dp_over_mu_q(mu, rate)
            assert field.metadata["regime"] == "navier-stokes"
            values.append(k)
    finally:
        api.STOKES_REYNOLDS = old
    values = np.array(values)
    assert values.max() / values.min() - 1 <= 0.005


def test_low_reynolds_reuses_one_scaled_stokes_solve():
    slow, k1 = _dp_over_mu_q(1.0, 1e-4)
    field = flowfield.solve(GEOMETRY, Fluid(viscosity=0.5), 3e-4, resolution=COARSE)
    assert slow.metadata["regime"] == "stokes" and "scaled_from" in field.metadata
    again = flowfield.solve(GEOMETRY, Fluid(viscosity=2.0), 2e-4, resolution=COARSE)
    assert again.metadata["cache"]["hit"]  # one Stokes field serves every rate and viscosity
    Q = 3e-4 / 923.0
    assert field.pressure_drop == pytest.approx(k1 * 0.5 * Q, rel=1e-9)
    assert field.metadata["reynolds_throat"] < flowfield.api.STOKES_REYNOLDS


def test_cache_hit_and_damaged_entry(tmp_path):
    fluid = Fluid(viscosity="60 cP")
    first = flowfield.solve(GEOMETRY, fluid, 0.2, resolution=COARSE)
    assert first.metadata["cache"]["hit"] is False
    second = flowfield.solve(GEOMETRY, fluid, 0.2, resolution=COARSE)
    assert second.metadata["cache"]["hit"] is True
    assert np.array_equal(first.uz, second.uz) and second.pressure_drop == first.pressure_drop
    path = second.metadata["cache"]["path"]
    with open(path, "wb") as fh:
        fh.write(b"not a field")
    third = flowfield.solve(GEOMETRY, fluid, 0.2, resolution=COARSE)
    assert third.metadata["cache"]["hit"] is False and third.pressure_drop == first.pressure_drop
    other = flowfield.solve(GEOMETRY, Fluid(viscosity="61 cP"), 0.2, resolution=COARSE)
    assert other.metadata["cache"]["path"] != path


def test_mass_balance_and_reynolds_in_metadata():
    field = flowfield.solve(GEOMETRY, Fluid(), 0.2, resolution=COARSE)
    meta = field.metadata
    assert meta["outflow_m3_s"] == pytest.approx(meta["inflow_m3_s"], rel=1e-3)
    assert meta["inflow_m3_s"] == pytest.approx(0.2 / 923.0, rel=1e-12)
    D, d = GEOMETRY.pipe_diameter, GEOMETRY.restriction_diameter
    assert meta["reynolds_throat"] / meta["reynolds_pipe"] == pytest.approx(D / d)
    assert field.pressure_drop > 0


def test_table_4_throat_reynolds_warns():
    from fiberdesign.flowfield.api import check_regime

    with pytest.warns(flowfield.FlowRegimeWarning, match="throat Reynolds number 3342 exceeds 2300"):
        re = check_regime(GEOMETRY, Fluid(), 1.0)
    assert re["reynolds_throat"] == pytest.approx(3342, abs=1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_regime(GEOMETRY, Fluid(), 0.5)  # throat Re 1671: no warning


def test_warm_start_needs_fewer_iterations():
    fluid = Fluid()
    cold = flowfield.solve(GEOMETRY, fluid, 0.3, resolution=COARSE, cache=False)
    warm = flowfield.solve(GEOMETRY, Fluid(viscosity=0.0606), 0.3, resolution=COARSE, initial=cold, cache=False)
    assert warm.metadata["iterations"] < cold.metadata["iterations"]
    assert warm.pressure_drop == pytest.approx(cold.pressure_drop, rel=0.05)


def test_non_convergence_raises_with_residual_history():
    xi, z = grid_faces(GEOMETRY, COARSE)
    with pytest.raises(FlowSolveError, match="the flow solve failed.*residuals") as info:
        solve_pipe_flow(xi, z, GEOMETRY.radius_at, 0.06, 923.0, 1e-3, inertia=True, max_iterations=2)
    assert len(info.value.residuals) == 2


def test_a_spurious_converged_field_is_a_flow_solve_error_not_a_flow(tmp_path, monkeypatch):
    """Reference: a steady contraction flow's largest speed is a few times the throat's mean (Poiseuille's
    centreline 2 x; every field of this machine's cache lay within 1.16-2.0 x). At a throat Reynolds number of
    1.4e4 on the coarse grid Newton's iterations settle at 7e109 m/s with a relative change of 0 (a campaign
    scene of the time-against-error sweep, used by its two-way runs); the solve must refuse it (tolerance:
    10 x the throat's mean), and so must the cache if such a field is in it."""
    fluid, rate = Fluid(viscosity=0.014060128118422395), 0.9843110557246861
    with pytest.raises(FlowSolveError, match="spurious field: its largest speed, 7.29e\\+109 m/s"):
        flowfield.solve(GEOMETRY, fluid, rate, resolution=COARSE, cache=True)
    assert not list((tmp_path / "cache").rglob("*.npz"))  # nothing cached either
    from fiberdesign.flowfield import api

    with monkeypatch.context() as m:  # a cache filled before the check (as this machine's was)
        m.setattr(api, "_refuse_spurious", lambda *args: None)
        flowfield.solve(GEOMETRY, fluid, rate, resolution=COARSE, cache=True)
    assert len(list((tmp_path / "cache").rglob("*.npz"))) == 1
    with pytest.raises(FlowSolveError, match="spurious field"):  # read back: refused all the same
        flowfield.solve(GEOMETRY, fluid, rate, resolution=COARSE, cache=True)
    healthy = flowfield.solve(GEOMETRY, Fluid(viscosity=0.06), rate, resolution=COARSE, cache=False)
    throat = rate / 923.0 / (np.pi * (GEOMETRY.restriction_diameter / 2) ** 2)
    assert 1.0 < np.abs(healthy.uz).max() / throat < 2.5


def test_a_singular_linear_system_is_a_flow_solve_error(monkeypatch):
    # A taper a grain long closing a silo's radius made SuperLU raise "Factor is exactly singular" (a
    # RuntimeError) out of the iterations: it is a failure of this geometry, reported as a flow solve's
    from fiberdesign.flowfield import solver

    def singular(self, A, b, x0, reuse):
        raise RuntimeError("Factor is exactly singular")

    monkeypatch.setattr(solver._LinearSolver, "solve", singular)
    xi, z = grid_faces(GEOMETRY, COARSE)
    with pytest.raises(FlowSolveError, match="singular"):
        solve_pipe_flow(xi, z, GEOMETRY.radius_at, 0.06, 923.0, 1e-3, inertia=True, max_iterations=2)


def test_bad_rate_is_an_input_error():
    with pytest.raises(InputError, match="mass_flow_rate must be a finite number > 0"):
        flowfield.solve(GEOMETRY, Fluid(), -1.0)


def test_save_load_and_refuse_foreign_files(tmp_path):
    field = flowfield.solve(GEOMETRY, Fluid(), 0.2, resolution=COARSE)
    back = FlowField.load(field.save(tmp_path / "f.npz"))
    pts = np.array([[0.05, 0.001, 0.002], [0.135, 0.0, 0.001]])
    for a, b in zip(field.evaluate(pts), back.evaluate(pts)):
        assert np.array_equal(a, b)
    assert back.metadata["mass_flow_rate"] == 0.2
    (tmp_path / "junk.npz").write_bytes(b"junk")
    with pytest.raises(InputError, match="a FlowField .npz"):
        FlowField.load(tmp_path / "junk.npz")


def test_zero_outside_the_fluid():
    field = flowfield.solve(GEOMETRY, Fluid(), 0.2, resolution=COARSE)
    outside = np.array([[-0.01, 0, 0], [0.2, 0, 0], [0.135, 0.005, 0], [0.05, 0.0, 0.013]])
    for values in field.evaluate(outside):
        assert np.all(values == 0.0)
    inside = field.velocity(np.array([[0.135, 0.0, 0.0]]))
    mean_throat_speed = 0.2 / 923.0 / (np.pi * GEOMETRY.restriction_diameter**2 / 4)
    assert inside[0, 0] > mean_throat_speed


def test_cli_flow_json_and_png(tmp_path, capsys):
    scene = tmp_path / "scene.toml"
    scene.write_text('[operation]\nmass_flow_rate = "0.2 kg/s"\n')
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        code = main(["flow", str(scene), "--out", str(tmp_path / "out"), "--resolution", "0.5", "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["pressure_drop_Pa"] > 0 and summary["reynolds_throat"] > 0
    assert (tmp_path / "out" / "flow.png").stat().st_size > 20_000
    assert FlowField.load(tmp_path / "out" / "flow.npz").pressure_drop == pytest.approx(summary["pressure_drop_Pa"])


def test_shipped_table_4_field_is_current_and_seeds_the_cache():
    """data/flow_table4.npz was made by the project's command for today's solver and grid."""
    from dataclasses import asdict

    from fiberdesign import Scene
    from fiberdesign.flowfield.api import DEFAULT_GRID, _key

    shipped = flowfield.default_field()
    scene = Scene()
    made = shipped.metadata["made_by"]
    assert made["command"].startswith("fiberdesign flow data/table4.toml")
    assert Scene.from_dict(made["scene"]) == scene
    key = _key("navier-stokes", scene.geometry, DEFAULT_GRID, density=scene.fluid.density,
               viscosity=scene.fluid.viscosity, mass_flow_rate=scene.operation.mass_flow_rate)
    assert shipped.metadata["cache_key"] == key, "stale: rerun the command in data/README.md"
    assert shipped.metadata["grid"] == asdict(DEFAULT_GRID)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        field = flowfield.solve(scene.geometry, scene.fluid, scene.operation.mass_flow_rate)
    assert field.metadata["cache"]["hit"] and field.pressure_drop == shipped.pressure_drop


def test_warm_restart_from_a_coupled_field_reuses_its_factorization():
    """A re-solve warm-started from a field that kept its LU factorises nothing (GMRES + old LU)
    and agrees with a cold solve of the same problem within the iteration tolerance."""
    first = flowfield.solve(GEOMETRY, Fluid(), 0.3, resolution=COARSE, cache=False)
    warm = flowfield.solve(GEOMETRY, Fluid(viscosity=0.0606), 0.3, resolution=COARSE, initial=first, cache=False)
    assert warm.factorization is not None
    again = flowfield.solve(GEOMETRY, Fluid(viscosity=0.0612), 0.3, resolution=COARSE, initial=warm, cache=False)
    assert again.metadata["lu_factorizations"] == 0 and again.metadata["preconditioned_gmres_solves"] >= 1
    cold = flowfield.solve(GEOMETRY, Fluid(viscosity=0.0612), 0.3, resolution=COARSE, cache=False)
    assert again.pressure_drop == pytest.approx(cold.pressure_drop, rel=1e-4)
    assert cold.factorization is None  # only coupled or warm-started fields keep ~100 MB of LU


def test_solid_fraction_is_checked_and_switches_to_volume_averaged_equations():
    xi, z = grid_faces(GEOMETRY, COARSE)
    shape = (z.size - 1, xi.size - 1)
    with pytest.raises(InputError, match=r"solid_fraction must be an array of shape"):
        flowfield.solve(GEOMETRY, Fluid(), 0.3, resolution=COARSE, solid_fraction=np.zeros((3, 3)))
    with pytest.raises(InputError, match=r"solid_fraction must be finite values in \[0, 1\)"):
        flowfield.solve(GEOMETRY, Fluid(), 0.3, resolution=COARSE, solid_fraction=np.ones(shape))
    plain = flowfield.solve(GEOMETRY, Fluid(), 0.3, resolution=COARSE, cache=False)
    solid = np.zeros(shape)
    centres = 0.5 * (z[1:] + z[:-1])
    solid[(centres > 0.06) & (centres < 0.08)] = 0.3  # a porous band upstream of the taper
    packed = flowfield.solve(GEOMETRY, Fluid(), 0.3, resolution=COARSE, solid_fraction=solid, cache=False)
    assert packed.metadata["outflow_m3_s"] == pytest.approx(packed.metadata["inflow_m3_s"], rel=1e-3)
    assert packed.pressure_drop > plain.pressure_drop  # faster interstitial flow, more shear


def test_a_throat_reynolds_number_beyond_the_laminar_solve_is_refused_before_it_starts():
    import time

    from fiberdesign import Fluid, Geometry
    from fiberdesign.errors import InputError

    start = time.perf_counter()
    with pytest.raises(InputError, match=r"mass_flow_rate and Fluid.viscosity.*<= 3e\+04.*2\.01e\+06 at 5 kg/s"):
        flowfield.solve(Geometry(), Fluid(viscosity="0.5 cP"), 5.0)
    assert time.perf_counter() - start < 5  # refused, not iterated (the solve itself fails after minutes)


def test_a_flow_that_does_not_converge_is_one_line_from_the_cli_not_an_internal_error(tmp_path, monkeypatch, capsys):
    """A geometry the solver cannot converge on (found with a 1 mm taper closing 11.5 mm of radius) is the
    scene's failure, said as such: exit 1, one line, never "internal error"."""
    from fiberdesign import Scene
    from fiberdesign.cli import main
    from fiberdesign.errors import FiberDesignError

    def fails(*args, **kwargs):
        raise FlowSolveError("no convergence to 1e-05 in 300 iterations", [0.64, 0.3, 0.21])

    monkeypatch.setattr(flowfield, "solve", fails)
    assert issubclass(FlowSolveError, FiberDesignError)
    path = Scene().to_toml(tmp_path / "scene.toml")
    assert main(["flow", str(path), "--out", str(tmp_path / "flow")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("fiberdesign: error: the flow solve failed") and "internal" not in err[0]
