"""Automatic time step: each limit against its formula (REFERENCES.md)."""

import math

import pytest

from fiberdesign import Fiber, Scene
from fiberdesign.mechanics import BondStiffness
from fiberdesign.timestep import (automatic_timestep, limits_for_scene, peak_flow_speed, rayleigh_step,
                                  timestep_limits)


def test_rayleigh_step_formula():
    # dt_R = pi R sqrt(rho/G) / (0.1631 nu + 0.8766), G = E / (2 (1 + nu))
    R, rho, E, nu = 0.8e-3, 1450.0, 100e6, 0.35
    G = E / (2 * 1.35)
    assert rayleigh_step(R, rho, E, nu) == pytest.approx(math.pi * R * math.sqrt(rho / G) / (0.1631 * nu + 0.8766))


def test_limits_follow_their_formulas():
    f = Fiber(spheres=25)
    m = f.sphere_mass
    k = BondStiffness.for_fiber(f)
    lim = timestep_limits(f, viscosity=0.06, max_speed=10.0)
    assert lim.bond_axial == pytest.approx(2 / math.sqrt(4 * k.axial / m))
    assert lim.bond_shear == pytest.approx(2 / math.sqrt(4 * k.shear / m))
    a = f.diameter / 2
    assert lim.hydrodynamic == pytest.approx(2 * (0.4 * m * a**2) / (8 * math.pi * 0.06 * a**3))  # 2 I / (8 pi mu a³)
    assert lim.travel == pytest.approx(0.5 * f.diameter / 10.0)
    assert lim.critical == min(lim.as_dict().values())


def test_vacuum_and_no_contacts_remove_limits():
    lim = timestep_limits(Fiber(), viscosity=None, max_speed=0.0, contacts=False)
    assert math.isinf(lim.hydrodynamic) and math.isinf(lim.travel) and math.isinf(lim.rayleigh)
    assert math.isfinite(lim.critical)


def test_softer_contacts_allow_a_longer_step():
    f = Fiber()
    hard = timestep_limits(f, None, 0.0, contact_softening=1.0)
    soft = timestep_limits(f, None, 0.0, contact_softening=0.01)
    assert soft.rayleigh == pytest.approx(10 * hard.rayleigh)  # dt_R ~ 1/sqrt(E)


def test_automatic_step_is_safety_times_critical():
    s = Scene()
    lim = limits_for_scene(s)
    assert automatic_timestep(lim, 0.15) == pytest.approx(0.15 * lim.critical)
    assert peak_flow_speed(s) == pytest.approx(2 * (1 / 923) / (math.pi * 0.00635**2 / 4))


def test_particle_has_only_contact_limits():
    lim = timestep_limits(Fiber(spheres=1, length=1.6e-3), None, 0.0)
    assert math.isinf(lim.bond_axial) and lim.controlling == "rayleigh"


def test_a_drag_held_past_the_resonance_phase_pumps_the_fastest_mode_and_the_failure_says_so(tmp_path):
    """Reference: a harmonic oscillator under velocity Verlet with a drag sampled every 5 steps and held
    (benchmarks/held_drag.py, the mechanism that tore a fiber in a balanced-preset rerun): damped below
    HELD_FORCE_RESONANCE, pumped from it (tolerance: the sweep's 0.1 rad grid). The presets' phases are
    2 N safety; a failure's hint names Numerics.drag_interval past the resonance only."""
    import importlib.util
    from pathlib import Path

    from fiberdesign.engine import FiberSystem
    from fiberdesign.timestep import HELD_FORCE_RESONANCE, TimestepLimits, held_force_phase

    spec = importlib.util.spec_from_file_location(
        "held_drag", Path(__file__).resolve().parents[2] / "benchmarks" / "held_drag.py")
    held_drag = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(held_drag)
    for drag in (0.01, 0.2):
        assert held_drag.oscillator_growth(HELD_FORCE_RESONANCE - 0.1, drag=drag, periods=200) < 0
        assert held_drag.oscillator_growth(HELD_FORCE_RESONANCE + 0.1, drag=drag, periods=200) > 0
    assert held_drag.oscillator_growth(0.3, every=1, drag=0.05, periods=200) < 0  # "accurate": damped
    assert held_force_phase(0.3e-6, 1e-6, 5) == pytest.approx(3.0)  # "balanced": past the resonance
    limits = TimestepLimits(1.0, 1.0, 1.0, 1e-6, 1.0, 1.0)
    for every, warned in ((5, True), (3, False), (1, False)):
        system = FiberSystem(Scene(), 0.3e-6, limits, None, every, True, tmp_path / "fiber.mol")
        assert ("Numerics.drag_interval" in system.describe_timestep()) == warned
        assert system.metadata()["held_force_phase_rad"] == pytest.approx(0.6 * every)


def test_a_scaled_rotational_inertia_lifts_the_rotation_limit_by_its_square_root():
    """I_s = s (2/5) m a²: the bending/twist limit scales by sqrt(s), the rotational relaxation by s until the
    translational one, 2 m / (3 pi mu d), is the shorter; the others do not move."""
    f = Fiber(spheres=25)
    one, many = (timestep_limits(f, viscosity=0.06, max_speed=10.0, inertia_scale=s) for s in (1.0, 25.0))
    assert many.bond_rotation == pytest.approx(5 * one.bond_rotation, rel=1e-12)
    assert many.hydrodynamic == pytest.approx(2 * f.sphere_mass / (3 * math.pi * 0.06 * f.diameter), rel=1e-12)
    assert (many.bond_axial, many.bond_shear, many.travel) == (one.bond_axial, one.bond_shear, one.travel)
    scene = Scene().replace(numerics__rotational_inertia=25.0)
    assert limits_for_scene(scene).bond_rotation == pytest.approx(5 * limits_for_scene(Scene()).bond_rotation)


def test_the_rotational_inertia_is_refused_below_one():
    from fiberdesign import InputError

    with pytest.raises(InputError, match=r"Numerics.rotational_inertia must be >= 1 .*; got 0.5"):
        Scene().replace(numerics__rotational_inertia=0.5)


def test_a_softened_bond_shear_lifts_the_shear_limit_by_one_over_its_square_root():
    """k_s = s 12 E I / L0³: the shear limit scales by 1 / sqrt(s) (omega² = 4 k_s / m), the rotation limit
    rises a little (its k_s L0² term), the axial, Rayleigh and travel limits do not move."""
    f = Fiber(spheres=25)
    one, soft = (timestep_limits(f, viscosity=0.06, max_speed=10.0, shear_softening=s) for s in (1.0, 0.25))
    assert soft.bond_shear == pytest.approx(2 * one.bond_shear, rel=1e-12)
    assert one.bond_rotation < soft.bond_rotation < 2 * one.bond_rotation
    assert (soft.bond_axial, soft.rayleigh, soft.travel) == (one.bond_axial, one.rayleigh, one.travel)
    scene = Scene().replace(numerics__bond_shear_softening=0.25)
    assert limits_for_scene(scene).bond_shear == pytest.approx(2 * limits_for_scene(Scene()).bond_shear)
