"""The fluid's force terms on spheres against their formulas (REFERENCES: Stokes, Schiller-Naumann)."""

import math

import numpy as np
import pytest

from fiberdesign import InputError, Scene
from fiberdesign.forces import FluidForces, add_zone_pull, fluid_terms, fluid_terms_of
from fiberdesign.hydrodynamics import Poiseuille, Quiescent, SimpleShear

MU, RHO_F, RHO_P, A = 0.06, 923.0, 1400.0, 0.8e-3


def _one(flow, v=(0, 0, 0), omega=(0, 0, 0), x=(0.0, 0.0, 0.0), gravity=(0.0, 0.0, 0.0), fluid_fraction=None):
    provider = FluidForces(flow, fluid_terms_of(MU, RHO_F, RHO_P, gravity), fluid_fraction=fluid_fraction)
    force, torque = provider.evaluate(np.array([x], float), np.array([v], float), np.array([omega], float),
                                      np.array([A]))
    return force[0], torque[0], provider


def test_slow_sphere_feels_stokes_drag_and_rotational_drag():
    v = np.array([1e-4, -2e-4, 0.5e-4])  # Re_p ~ 5e-3
    omega = np.array([0.0, 3.0, -1.0])
    force, torque, provider = _one(Quiescent(), v=v, omega=omega)
    re = RHO_F * np.linalg.norm(v) * 2 * A / MU
    assert force == pytest.approx(-6 * math.pi * MU * A * v * (1 + 0.15 * re**0.687), rel=1e-12)
    assert torque == pytest.approx(-8 * math.pi * MU * A**3 * omega, rel=1e-12)
    assert provider.largest_coefficient == pytest.approx(6 * math.pi * MU * A * (1 + 0.15 * re**0.687), rel=1e-12)


def test_schiller_naumann_correction_and_newton_regime():
    for re in (10.0, 500.0, 5000.0):
        speed = re * MU / (RHO_F * 2 * A)
        force, _, _ = _one(Quiescent(), v=(speed, 0, 0))
        f = 1 + 0.15 * re**0.687 if re <= 1000 else 0.44 * re / 24
        assert -force[0] == pytest.approx(3 * math.pi * MU * 2 * A * speed * f, rel=1e-12)


def test_pressure_gradient_force_weight_and_buoyancy():
    flow = Poiseuille(radius=0.0127, mean_speed=0.5, viscosity=MU)
    x = (0.0, 0.0, 0.0)
    u, grad_p, _ = flow.evaluate(np.array([x]))
    g = np.array([0.0, 0.0, -9.81])
    force, _, _ = _one(flow, v=u[0], x=x, gravity=g)  # moving with the fluid: no drag
    volume = 4 / 3 * math.pi * A**3
    assert force == pytest.approx(-volume * grad_p[0] + (RHO_P - RHO_F) * volume * g, rel=1e-12)
    scene = Scene()
    terms = fluid_terms(scene, g)
    assert terms.pressure.volume == terms.weight.volume == pytest.approx(scene.fiber.volume / scene.fiber.spheres)


def test_sphere_spinning_with_the_fluid_feels_no_torque():
    shear = SimpleShear(40.0)
    _, torque, _ = _one(shear, omega=(0, 0, -20.0), x=(0, 0.001, 0), v=(0.04, 0, 0))
    assert np.abs(torque).max() == 0.0


def test_analytic_flows_are_consistent():
    rng = np.random.default_rng(0)
    R, U = 0.01, 0.3
    pts = np.column_stack([rng.uniform(0, 1, 50), rng.uniform(-R, R, 50) / 1.5, rng.uniform(-R, R, 50) / 1.5])
    u, grad_p, w = Poiseuille(R, U, MU).evaluate(pts)
    h = 1e-7  # vorticity by central differences of the velocity
    for k, (i, j) in {1: (2, 0), 2: (0, 1)}.items():  # w_y = du_x/dz, w_z = -du_x/dy
        e = np.zeros(3)
        e[i if k == 1 else 1] = h
        du = (Poiseuille(R, U, MU).evaluate(pts + e)[0][:, 0] - Poiseuille(R, U, MU).evaluate(pts - e)[0][:, 0]) / (2 * h)
        assert w[:, k] == pytest.approx(du if k == 1 else -du, rel=1e-6, abs=1e-9)
    assert np.all(Poiseuille(R, U, MU).evaluate(np.array([[0, 2 * R, 0]]))[0] == 0)


def test_bad_parameters_name_themselves():
    with pytest.raises(InputError, match="FluidForces.viscosity must be a finite number > 0; got -1"):
        FluidForces(Quiescent(), fluid_terms_of(-1, RHO_F, RHO_P))
    with pytest.raises(InputError, match="FluidForces.gravity"):
        FluidForces(Quiescent(), fluid_terms_of(MU, RHO_F, RHO_P, gravity=(0, 9.81)))
    with pytest.raises(InputError, match="FluidForces.flow"):
        FluidForces(object(), fluid_terms_of(MU, RHO_F, RHO_P))


def test_the_compiled_hook_equals_the_provider_call_inside_and_past_the_outlet():
    """apply() (one compiled call, in place) against evaluate() (the Python path) on the shipped Table 4 field,
    alone and with the zone's pull."""
    from fiberdesign.flowfield.api import default_field

    from fiberdesign.flocculation import FlocculationZone
    from fiberdesign.hydrodynamics import OutletJet

    scene = Scene()
    g = scene.geometry
    jet = OutletJet(default_field(), g.length, g.restriction_diameter / 2)
    hydro = FluidForces(jet, fluid_terms(scene, (0.0, 0.0, -9.81)))
    rng = np.random.default_rng(7)
    n = 300
    x = np.column_stack([rng.uniform(g.taper_start - 0.03, g.length + 0.01, n),  # some past the outlet
                         rng.uniform(-0.012, 0.012, n), rng.uniform(-0.012, 0.012, n)])
    v, omega = rng.normal(0, 1, (n, 3)), rng.normal(0, 50, (n, 3))
    radius = np.full(n, 0.8e-3)
    zone = FlocculationZone(hydro, (g.taper_start - 0.02, 0.0, 0.0), 0.0127, scene.fluid.viscosity, 2e-3)
    for provider in (hydro, zone):
        for m in (n, 40, n):  # the work arrays kept for one length are remade for another
            force, torque = hydro.evaluate(x[:m], v[:m], omega[:m], radius[:m])
            inside = add_zone_pull(zone.pull, x[:m], radius[:m], force) if provider is zone else zone.inside_last
            fext, spin = np.full((m, 3), np.nan), np.ones((m, 3))
            provider.apply(x[:m], v[:m], omega[:m], radius[:m], fext, spin, 5.0)
            assert np.allclose(fext, force, rtol=1e-12, atol=1e-12 * np.abs(force).max())
            assert np.allclose(spin, 1 + 5 * torque, rtol=1e-12, atol=1e-12 * np.abs(torque).max())
            assert zone.inside_last == inside  # the zone's compiled call counts the spheres as its Python path
    assert (x[:, 0] > g.length).sum() > 10 and zone.inside_last > 10  # both paths were exercised


def test_drag_law_has_one_definition_for_numbers_arrays_and_the_kernel():
    """Reference: Schiller & Naumann (1933), C_D = 0.44 above Re_p = 1000 (Clift, Grace & Weber 1978). The
    branch-free fiberdesign.drag.drag_factor equals the two-branch law exactly, on numbers and arrays, and the
    force kernel compiled from it gives the same drag (rel 1e-12: the kernel recomputes Re_p from the slip)."""
    from fiberdesign.drag import drag_factor

    re = np.array([0.0, 1e-3, 1.0, 52.6, 263.0, 999.999, 1000.0, 1000.001, 5000.0])
    expected = np.where(re <= 1000, 1 + 0.15 * re**0.687, 0.44 * re / 24)
    assert np.array_equal(drag_factor(re), expected)
    assert [drag_factor(float(r)) for r in re] == list(expected)
    assert drag_factor(1000.0 + 1e-9) / drag_factor(1000.0) == pytest.approx(1.0, abs=0.005)  # the regimes meet
    for r in (263.0, 5000.0):
        speed = r * MU / (RHO_F * 2 * A)
        force, _, _ = _one(Quiescent(), v=(speed, 0, 0))
        assert -force[0] == pytest.approx(3 * math.pi * MU * (2 * A) * drag_factor(r) * speed, rel=1e-12)


def test_force_kernel_hindered_drag_equals_the_coupling_formula():
    """Reference: Di Felice (1994), as fiberdesign.coupling.hindered_drag writes it. Among other spheres
    (fluid fraction 0.6, Re_p 1..2000) the compiled force kernel gives the same drag (rel 1e-12)."""
    from fiberdesign.coupling import hindered_drag

    class Fraction:
        def at(self, x):
            return np.full(len(x), 0.6)

    for re in (1.0, 50.0, 2000.0):
        v = np.array([re * MU / (RHO_F * 2 * A), 0.0, 0.0])
        force, _, _ = _one(Quiescent(), v=v, fluid_fraction=Fraction())
        expected = hindered_drag(-v[None, :], np.array([0.6]), 2 * A, MU, RHO_F)[0]
        assert force == pytest.approx(expected, rel=1e-12)
