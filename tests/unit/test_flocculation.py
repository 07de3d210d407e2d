"""The flocculation zone's pull (fiberdesign.flocculation): F_i = 3 π μ d (x̄ − x_i) / t_f inside the zone."""

import math

import numpy as np
import pytest

from fiberdesign import Scene
from fiberdesign.engine import ForceFunction
from fiberdesign.flocculation import FlocculationZone


_no_flow = ForceFunction(lambda x, v, omega, radius: (np.zeros_like(x), np.zeros_like(x)))


def _apply(provider, x, v, omega, radius):
    """(force, torque) the provider writes in place (a torque array of zeros to add into)."""
    force, torque = np.full(x.shape, np.nan), np.zeros(x.shape)
    provider.apply(x, v, omega, radius, force, torque, 1.0)
    return force, torque


def test_pull_is_stokes_drag_toward_the_centre_of_the_spheres_inside_and_sums_to_zero():
    zone = FlocculationZone(_no_flow, (0.0, 0.0, 0.0), zone_radius=0.01, viscosity=0.06, time=2e-3)
    rng = np.random.default_rng(3)
    x = np.vstack([rng.uniform(-0.005, 0.005, (20, 3)), [[0.02, 0.0, 0.0], [0.0, 0.0, -0.011]]])  # 2 outside
    radius = np.full(len(x), 0.8e-3)
    force, _ = _apply(zone, x, np.zeros_like(x), np.zeros_like(x), radius)
    inside = x[:20]
    expected = 3 * math.pi * 0.06 * 1.6e-3 / 2e-3 * (inside.mean(axis=0) - inside)
    assert force[:20] == pytest.approx(expected, rel=1e-12)
    assert np.abs(force[:20].sum(axis=0)).max() < 1e-15 * np.abs(force).max() * 20  # no momentum given
    assert not force[20:].any() and zone.inside_last == 20


def test_a_lone_sphere_is_not_pulled_and_the_flow_force_is_kept():
    def push(x, v, omega, radius):
        return np.ones_like(x), None

    zone = FlocculationZone(ForceFunction(push), (0.0, 0.0, 0.0), 0.01, 0.06, 2e-3)
    force, torque = _apply(zone, np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), np.full(1, 1e-3))
    assert (force == 1).all() and not torque.any()


def test_zone_of_a_scene_is_the_sphere_inscribed_at_the_pipe_entrance():
    scene = Scene().replace(operation__injection_mode="flocculation-zone", operation__flocculation_time="5 ms")
    zone = FlocculationZone.for_scene(scene, _no_flow)
    assert zone.zone_radius == scene.geometry.pipe_diameter / 2
    assert zone.centre[0] == pytest.approx(scene.domain_start + scene.geometry.pipe_diameter / 2)
    assert zone.time == 5e-3 and zone.viscosity == scene.fluid.viscosity
