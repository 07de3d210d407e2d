"""Two-way coupled runs end to end: exchanges, momentum balance, pressure signal, auto mode."""

import numpy as np
import pytest

from fiberdesign import flowfield
from fiberdesign import InputError, Scene
from fiberdesign.hydrodynamics import Poiseuille
from fiberdesign.run import simulate

pytestmark = pytest.mark.engine

SHORT = Scene().replace(operation__injection_time=0.02, numerics__coupling_interval=1000)  # Table 4, 9 fibers


@pytest.fixture(scope="module")
def coarse_flow():
    """The Table 4 flow on half the default grid: each re-solve costs a quarter."""
    return flowfield.solve(SHORT.geometry, SHORT.fluid, SHORT.operation.mass_flow_rate, resolution=0.5)


def test_two_way_run_conserves_momentum_at_every_exchange_and_records_the_pressure_drop(tmp_path, coarse_flow):
    """Reference: the drag on the spheres equals minus what the fluid received, to round-off (1e-12 of
    the largest drag), at every exchange; a fiber in the throat raises the inlet-outlet pressure drop."""
    every = SHORT.replace(numerics__coupling="two-way", numerics__coupling_tolerance=0.0)  # re-solve at each check
    result = simulate(every, tmp_path / "run", flow=coarse_flow, plot=False)
    m = result.metadata
    assert m["coupling"] == "two-way"
    summary = m["two_way"]
    assert summary["exchanges"] >= 5 and summary["exchanges"] == summary["checks"]
    assert summary["switched_on_at_s"] == 0.0
    assert summary["momentum_residual_relative"] <= 1e-12
    assert summary["max_solid_fraction"] > 0.05
    series = result.series
    assert "pressure_drop_Pa" in series and np.isfinite(series.pressure_drop_Pa).all()
    assert series.pressure_drop_Pa.max() > 1.02 * coarse_flow.pressure_drop  # the fibers add resistance
    assert summary["pressure_drop_first_Pa"] == pytest.approx(coarse_flow.pressure_drop, rel=0.02)
    # 9 fibers pass one by one (no plug): the pressure signal reads no bridging either
    assert result.outcome == "none" and summary["pressure_signal"]["outcome"] == "none"
    assert summary["verdict"] == {"outcome": "none", "fibers": "none", "pressure_signal": "none", "agree": True,
                                  "rule": summary["verdict"]["rule"]}
    assert "outcome none (pressure signal: none, agrees)" in result.summary()


def test_auto_mode_stays_one_way_below_its_solid_fraction(tmp_path, coarse_flow):
    """coupling_solid_fraction = 1 is never reached: no exchange, the one-way field's pressure drop."""
    scene = SHORT.replace(numerics__coupling="auto", numerics__coupling_solid_fraction=1.0)
    result = simulate(scene, tmp_path / "auto", flow=coarse_flow, plot=False)
    summary = result.metadata["two_way"]
    assert summary["exchanges"] == 0 and summary["switched_on_at_s"] is None
    assert np.allclose(result.series.pressure_drop_Pa, coarse_flow.pressure_drop)
    assert result.outcome == simulate(SHORT, tmp_path / "one", flow=coarse_flow, plot=False).outcome


def test_two_way_needs_a_solved_flow_field(tmp_path):
    scene = SHORT.replace(numerics__coupling="two-way")
    with pytest.raises(InputError, match="flow"):
        simulate(scene, tmp_path / "x", flow=Poiseuille(0.0127, 1.0, 0.06), plot=False)


def test_two_way_is_refused_on_several_ranks_with_the_hook_and_allowed_with_the_fix(tmp_path, monkeypatch):
    """Each rank's callback sees its own spheres only: a two-way exchange there would deposit part of them.
    The compiled fix sums the deposits over the ranks (tests/integration/test_fluid_fix.py), so it may."""
    from fiberdesign.runtime import check_ranks

    monkeypatch.setenv("PMI_SIZE", "2")
    monkeypatch.setenv("FIBERDESIGN_FORCES", "hook")
    with pytest.raises(InputError, match="Numerics.coupling.*several MPI ranks with the Python hook"):
        simulate(SHORT.replace(numerics__coupling="two-way"), tmp_path / "x", plot=False)
    monkeypatch.delenv("FIBERDESIGN_FORCES")  # the default: the fix
    check_ranks(SHORT.replace(numerics__coupling="two-way", operation__injection_mode="flocculation-zone"))
    monkeypatch.setenv("FIBERDESIGN_FORCES", "numba")
    with pytest.raises(InputError, match="FIBERDESIGN_FORCES must be one of hook, fix; got 'numba'"):
        check_ranks(SHORT)
    monkeypatch.delenv("PMI_SIZE")  # on one rank too, before the flow or the engine
    with pytest.raises(InputError, match="FIBERDESIGN_FORCES must be one of hook, fix"):
        simulate(SHORT, tmp_path / "y", plot=False)
    assert not (tmp_path / "y").exists()


def test_a_coupling_grid_whose_clean_flow_is_spurious_is_refused_naming_its_knob(tmp_path, monkeypatch):
    """A two-way run at a throat Reynolds number of 1.4e4 (a scene of the time-against-error sweep): its
    coupling grid's clean flow (Numerics.coupling_resolution 0.5) converges to a spurious field (7e109 m/s),
    whose re-solves once ran for hours; the run is refused before the engine starts, naming the knob, and
    the one-way field's grid (resolution 1) gives a physical flow."""
    from fiberdesign.flowfield.solver import FlowSolveError
    from fiberdesign.two_way import TwoWayForces

    monkeypatch.setenv("FIBERDESIGN_CACHE", str(tmp_path / "cache"))
    scene = Scene().replace(fluid__viscosity=0.014060128118422395, operation__mass_flow_rate=0.9843110557246861,
                            numerics__coupling="two-way")
    field = flowfield.solve(scene.geometry, scene.fluid, scene.operation.mass_flow_rate)  # the one-way grid
    with pytest.raises(FlowSolveError, match="spurious field.*Numerics.coupling_resolution = 0.5"):
        TwoWayForces(scene, field, resolution=0.5)
    assert TwoWayForces(scene, field, resolution=1.0).baseline == pytest.approx(field.pressure_drop)
