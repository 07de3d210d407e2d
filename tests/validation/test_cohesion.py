"""Cohesive (JKR) contacts through the engine against Johnson-Kendall-Roberts theory.

Reference: the force-controlled pull-off force of two equal elastic spheres
with work of adhesion w (Fiber.cohesion), F_c = 1.5 pi w R*, R* = R/2
(Johnson, Kendall & Roberts 1971). Tolerance 5 % (the load ramps over a finite time).
The viscoelastic damping that stands in for the coefficient of restitution
is checked against a head-on collision: restitution within 2 % at the
reference speed.
"""

import math

import numpy as np
import pytest

from fiberdesign import Fiber, Scene
from fiberdesign.engine import COLLISION_SPEED, Engine, ForceFunction, build_fiber_system

pytestmark = pytest.mark.engine

D = 1.6e-3


def _pair(tmp_path, cohesion, gap, velocity=0.0):
    scene = Scene(fiber=Fiber(spheres=1, length=D, diameter=D, cohesion=cohesion))
    engine = Engine(tmp_path)
    system = build_fiber_system(engine, scene, walls=False, viscosity=None, max_speed=2.0)
    engine.add_fibers([[0.05, 0, 0], [0.05 + D + gap, 0, 0]], [[1, 0, 0], [1, 0, 0]],
                      velocities=[[velocity, 0, 0], [-velocity, 0, 0]])
    return engine, system, scene


def test_jkr_pull_off_force(tmp_path):
    work = 0.05  # J/m², work of adhesion
    expected = 1.5 * math.pi * work * (D / 4)
    engine, system, scene = _pair(tmp_path, work, gap=-1e-7)  # just touching: adhesion pulls them in
    with engine:
        engine.command("fix hold all setforce NULL 0.0 0.0")
        rate = expected / 0.1  # N/s: from zero to the expected pull-off in 0.1 s
        state = {"force": 0.0}

        def pull(x, v, w, r):
            ids = engine.ids()
            f = np.zeros_like(x)
            state["force"] = rate * engine.step * system.timestep
            f[ids == 1, 0], f[ids == 2, 0] = -state["force"], state["force"]
            f -= 1e-3 * v  # a light drag damps the contact's vibration (quasi-static pull)
            return f, None

        engine.set_force_provider(ForceFunction(pull))
        engine.run(int(0.005 / system.timestep), chunk=1000)  # settle into adhesive contact
        separated_at = None
        for _ in range(2000):
            engine.run(100, chunk=100)
            x = engine.gather("x")
            if x[1, 0] - x[0, 0] > D * 1.01:
                separated_at = state["force"]
                break
    assert separated_at is not None, "the spheres never separated"
    print(f"JKR pull-off {separated_at:.4e} N, expected {expected:.4e} N ({separated_at / expected - 1:+.2%})")
    assert separated_at == pytest.approx(expected, rel=0.05)


def test_cohesive_contacts_keep_the_restitution(tmp_path):
    engine, system, scene = _pair(tmp_path, cohesion=1e-9, gap=0.05e-3, velocity=COLLISION_SPEED / 2)
    with engine:
        engine.run(20000, chunk=20000)
        v = engine.gather("v")
    e = (v[1, 0] - v[0, 0]) / COLLISION_SPEED
    print(f"restitution {e:.4f}, target {scene.fiber.restitution}")
    assert e == pytest.approx(scene.fiber.restitution, rel=0.02)
