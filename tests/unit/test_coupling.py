"""Deposition onto the flow grid, gathering from it, and the hindered (Di Felice) drag."""

import numpy as np
import pytest

from fiberdesign import InputError, Scene
from fiberdesign.coupling import (CouplingGrid, axial_radial, deposit, gather, hindered_drag,
                                  kernel_weights)
from fiberdesign.drag import di_felice_exponent
from fiberdesign.flowfield import DEFAULT_GRID, grid_faces


@pytest.fixture(scope="module")
def grid():
    geometry = Scene().geometry
    xi, z = grid_faces(geometry, DEFAULT_GRID)
    return geometry, CouplingGrid.build(xi, z, geometry.radius_at)


def _spheres(geometry, n, rng):
    """n points inside the pipe (through the taper and throat), random directions around the axis."""
    x = rng.uniform(0.0, geometry.length, n)
    r = np.array([geometry.radius_at(v) for v in x]) * np.sqrt(rng.uniform(0, 0.95, n))
    angle = rng.uniform(0, 2 * np.pi, n)
    return np.column_stack([x, r * np.cos(angle), r * np.sin(angle)])


def test_deposition_conserves_solid_volume_and_momentum_to_round_off(grid):
    """Reference: the kernel is normalised on the grid, so sum phi V = sum V_p and sum f V = -sum F (axial,
    and radial components along each sphere's own radial direction) to round-off (1e-12 relative)."""
    geometry, g = grid
    rng = np.random.default_rng(1)
    points = _spheres(geometry, 2000, rng)
    d = 1e-3
    volumes = np.full(len(points), np.pi * d**3 / 6)
    forces = rng.normal(size=(len(points), 3)) * 1e-4
    weights = kernel_weights(g, points, width=1.5 * d, diameter=d)
    assert np.allclose(np.asarray(weights.sum(axis=1)).ravel(), 1.0, rtol=0, atol=1e-13)
    phi, source = deposit(g, weights, points, volumes, forces)
    assert (phi * g.volume).sum() == pytest.approx(volumes.sum(), rel=1e-12)
    axial, radial = axial_radial(points, forces).T
    assert (source[1] * g.volume).sum() == pytest.approx(-axial.sum(), rel=1e-12, abs=1e-18)
    assert (source[0] * g.volume).sum() == pytest.approx(-radial.sum(), rel=1e-12, abs=1e-18)
    assert phi.min() >= 0


def test_kernel_is_at_least_a_sphere_wide_and_spreads_over_that_width(grid):
    """A kernel narrower than the sphere is refused, naming the parameter. One sphere on the axis in the
    throat (uniform 0.125 mm cells): the deposit's axial second moment is sigma² (Gaussian, sigma = width /
    2) within 10 % when the kernel spans several cells (the grid's spacing adds dz²/12 to it)."""
    geometry, g = grid
    with pytest.raises(InputError, match="kernel_width"):
        kernel_weights(g, np.zeros((1, 3)), width=0.5e-3, diameter=1e-3)
    x0 = 0.5 * (geometry.throat_start + geometry.length)
    width = 8 * np.diff(g.z_faces)[np.searchsorted(g.z_faces, x0)]
    weights = kernel_weights(g, np.array([[x0, 0.0, 0.0]]), width=width, diameter=0.5e-3)
    phi, _ = deposit(g, weights, np.array([[x0, 0.0, 0.0]]), [1.0], np.zeros((1, 3)))
    mass = phi * g.volume
    second = (mass * (g.z - x0) ** 2).sum() / mass.sum()
    assert np.sqrt(second) == pytest.approx(width / 2, rel=0.1)


def test_gather_is_the_adjoint_of_deposit(grid):
    """sum_p F_p u_p = -sum_c f_c V_c u_c for any cell field u (the same weights both ways), and a uniform
    field gathers to itself."""
    geometry, g = grid
    rng = np.random.default_rng(2)
    points = _spheres(geometry, 300, rng)
    weights = kernel_weights(g, points, width=2e-3, diameter=1e-3)
    field = rng.normal(size=g.shape)
    forces = np.zeros((300, 3))
    forces[:, 0] = rng.normal(size=300)
    _, source = deposit(g, weights, points, np.zeros(300), forces)
    assert (forces[:, 0] * gather(weights, field)).sum() == pytest.approx(-(source[1] * g.volume * field).sum())
    assert np.allclose(gather(weights, np.full(g.shape, 3.0)), 3.0)
    assert gather(weights, np.stack([field, 2 * field])).shape == (300, 2)


def test_di_felice_drag_is_the_single_sphere_drag_at_eps_1_and_hinders_below():
    """Reference: Di Felice (1994). eps = 1: 3 pi mu d (u - v) f(Re), f = 1 + 0.15 Re^0.687. chi(Re) at
    Re = 10^1.5 is 3.7 - 0.65 = 3.05, and tends to 3.7 far from it. At eps = 0.4 the drag on the superficial
    slip is eps^-chi times the single sphere's on that slip."""
    mu, rho, d = 0.06, 1000.0, 1e-3
    slip = np.array([[0.01, 0.0, 0.0], [0.0, 0.002, -0.001]])
    single = hindered_drag(slip, np.ones(2), d, mu, rho)
    re = rho * d * np.linalg.norm(slip, axis=1) / mu
    assert np.allclose(single, 3 * np.pi * mu * d * (1 + 0.15 * re**0.687)[:, None] * slip, rtol=1e-12)
    assert di_felice_exponent(10**1.5) == pytest.approx(3.05)
    assert di_felice_exponent(1e-6) == pytest.approx(3.7, abs=1e-6)
    eps = 0.4
    hindered = hindered_drag(slip, np.full(2, eps), d, mu, rho)
    re_s = eps * re
    expected = 3 * np.pi * mu * d * (1 + 0.15 * re_s**0.687)[:, None] * eps * slip * eps ** (
        -di_felice_exponent(re_s))[:, None]
    assert np.allclose(hindered, expected, rtol=1e-12)


def _provider(**changes):
    """A TwoWayForces on the shipped Table 4 field."""
    from fiberdesign import flowfield
    from fiberdesign.two_way import TwoWayForces

    scene = Scene()
    field = flowfield.default_field()
    return scene, field, TwoWayForces(scene, field, **changes)


def _fiber_in_throat(scene):
    g = scene.geometry
    x = np.linspace(g.throat_start + 1e-3, g.throat_start + 1e-3 + 0.012, scene.fiber.spheres)
    return np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])


def test_a_diverged_re_solve_stops_the_run_with_its_cause(monkeypatch):
    """A re-solve whose pressure drop is 1e5 x the clean flow's is not taken: the provider keeps the old
    field and holds a SimulationUnstable naming the diverged solve, for the run to raise."""
    from fiberdesign import flowfield
    scene, field, provider = _provider()
    monkeypatch.setattr(flowfield, "solve", lambda *a, **k: field.scaled(1.0, 1e5, dict(field.metadata)))
    x = _fiber_in_throat(scene)
    provider.evaluate(x, np.zeros_like(x), np.zeros_like(x), np.full(len(x), scene.fiber.diameter / 2))
    assert provider.unstable is not None and "re-solve diverged, warm and cold" in provider.unstable.cause
    assert "throat Reynolds number" in provider.unstable.cause and "coupling_interval" in provider.unstable.remedy
    assert provider.field is field and provider.exchanges == [] and provider.cold_solves == 1


def test_a_drag_too_stiff_for_the_step_is_named():
    """b dt / m > 1 (here a step of 1 s against a sphere's 4 mg): the explicit drag would blow up."""
    scene, field, provider = _provider()
    provider.step_time = 1.0
    x = _fiber_in_throat(scene)
    provider.evaluate(x, np.zeros_like(x), np.zeros_like(x), np.full(len(x), scene.fiber.diameter / 2))
    assert provider.unstable is not None and "b dt / m" in provider.unstable.cause
    assert "timestep_safety" in provider.unstable.remedy
    assert len(provider.exchanges) == 1  # the exchange itself went through, balanced
    e = provider.exchanges[0]
    assert e["drag_axial_N"] == pytest.approx(-e["fluid_received_axial_N"], rel=1e-12)


def test_the_held_field_drag_is_the_kernel_drag_law():
    """Between exchanges the spheres' drag comes from the compiled one-way pass at the held fluid fraction;
    reference: the Di Felice coefficients of ``coupling.drag_coefficients`` (used at the exchanges), 1e-12."""
    from fiberdesign.coupling import drag_coefficients
    from fiberdesign.forces import FluidForces, fluid_terms_of
    from fiberdesign.hydrodynamics import Quiescent

    class Held:
        def __init__(self, eps):
            self.eps = eps

        def at(self, points):
            return self.eps

    rng = np.random.default_rng(5)
    n, d, mu, rho = 40, 1.6e-3, 0.06, 923.0
    v = rng.normal(0, 2.0, (n, 3))  # slip -v in still fluid: Re_s from 0 to ~300
    eps = rng.uniform(0.3, 1.0, n)
    eps[:5] = 1.0
    provider = FluidForces(Quiescent(), fluid_terms_of(mu, rho, 1400.0, volume=1e-9), fluid_fraction=Held(eps))
    force, _ = provider.evaluate(np.zeros((n, 3)), v, np.zeros((n, 3)), np.full(n, d / 2))
    b = drag_coefficients(-v, eps, d, mu, rho)
    assert np.allclose(force, -b[:, None] * v, rtol=1e-12, atol=0)
    assert provider.largest_coefficient == pytest.approx(b.max(), rel=1e-12)


def test_a_still_plug_is_solved_once_and_a_moving_one_again():
    """coupling_tolerance: the flow is re-solved only when the fibers' drag load has moved by more than the
    tolerance times the pressure drop. Spheres held still in the throat: one exchange over ten checks;
    the same spheres moved upstream into the pipe, where they carry a sixteenth of the load: a new one."""
    scene, field, provider = _provider(exchange_every=1, tolerance=0.02)
    x = _fiber_in_throat(scene)
    still, radius = np.zeros_like(x), np.full(len(x), scene.fiber.diameter / 2)
    for _ in range(10):
        provider.evaluate(x, still, still, radius)
    assert len(provider.exchanges) == 1 and provider.checks == 10
    assert provider.field.pressure_drop > 1.01 * field.pressure_drop
    upstream = x - np.array([scene.geometry.throat_start - 0.005, 0, 0])
    provider.evaluate(upstream, still, still, radius)
    assert len(provider.exchanges) == 2 and provider.field.pressure_drop < provider.exchanges[0]["pressure_drop_Pa"]
    # tolerance 0 re-solves at every check
    _, _, every = _provider(exchange_every=1, tolerance=0.0)
    for _ in range(3):
        every.evaluate(x, still, still, radius)
    assert len(every.exchanges) == 3


def test_a_warm_re_solve_that_diverges_is_solved_again_cold(monkeypatch):
    """Newton from the previous field can diverge after a large change of the plug (seen at throat Re 1.7e4):
    the exchange solves again from the plug flow (Picard first) and counts it; the balance still holds."""
    from fiberdesign import flowfield
    from fiberdesign.flowfield.solver import FlowSolveError

    scene, field, provider = _provider()
    real = flowfield.solve

    def warm_fails(*args, **kw):
        if kw.get("initial") is not None:
            raise FlowSolveError("Newton's iterations diverge", [0.1, 3.0])
        return real(*args, **kw)

    monkeypatch.setattr(flowfield, "solve", warm_fails)
    x = _fiber_in_throat(scene)
    provider.evaluate(x, np.zeros_like(x), np.zeros_like(x), np.full(len(x), scene.fiber.diameter / 2))
    assert provider.unstable is None and provider.cold_solves == 1 and len(provider.exchanges) == 1
    e = provider.exchanges[0]
    assert e["drag_axial_N"] == pytest.approx(-e["fluid_received_axial_N"], rel=1e-12)
    assert e["pressure_drop_Pa"] > field.pressure_drop


def test_the_coupled_flow_lives_on_its_own_coarser_grid():
    """coupling_resolution 0.5: the re-solves run on the default grid refined by 0.5 (a quarter of the
    cells), warm-started from that grid's clean flow; the balance holds there; once the grid is empty
    the one-way field on its own grid comes back."""
    from fiberdesign.flowfield import DEFAULT_GRID

    scene, field, provider = _provider(exchange_every=1, resolution=0.5)
    assert provider.spec == DEFAULT_GRID.refine(0.5) and provider.grid.shape == provider.coupled_clean.uz.shape
    assert provider.grid.volume.size * 3.5 < field.uz.size
    x = _fiber_in_throat(scene)
    still, radius = np.zeros_like(x), np.full(len(x), scene.fiber.diameter / 2)
    provider.evaluate(x, still, still, radius)
    e = provider.exchanges[0]
    assert e["drag_axial_N"] == pytest.approx(-e["fluid_received_axial_N"], rel=1e-12)
    assert provider.field.uz.shape == provider.grid.shape and e["pressure_drop_Pa"] > 1.01 * provider.baseline
    assert provider.baseline == pytest.approx(field.pressure_drop, rel=0.03)  # the two grids' clean flows
    gone = x + np.array([1.0, 0, 0])  # past the outlet
    provider.evaluate(gone, still, still, radius)
    assert provider.field is field
