"""The silo's clog rule and avalanche count (fiberdesign.clogging), on rows fed by hand: no engine."""

import pytest

from fiberdesign.clogging import (FLAT_TAPER, GLASS_REPOSE_ANGLE, Avalanches, ClogRule, air_drag_share, bottom_angle,
                                  silo_scene)
from fiberdesign.run import runnable_steps


class Commands:
    """Stands in for the engine: keeps the LAMMPS commands a blow sends."""

    def __init__(self):
        self.sent = []

    def commands(self, lines):
        self.sent.append(list(lines))


def row(passed: int, held: int, backlog: int = 1) -> dict:
    return {"fibers_passed": passed, "fibers_held": held, "injection_backlog": backlog}


def feed(reporter, rows, dt=0.01, start=0.0):
    for k, r in enumerate(rows):
        reporter.observed(start + k * dt, r)


def test_a_silo_scene_is_valid_runnable_and_its_air_does_not_matter():
    scene = silo_scene(3.0)
    assert scene.geometry.restriction_diameter == pytest.approx(3.0 * scene.fiber.diameter)
    assert scene.fiber.spheres == 1 and scene.operation.gravity == "downward-flow"
    dt, every = runnable_steps(scene)
    assert dt > 0 and every >= 1
    assert air_drag_share(scene) < 0.01  # the fluid pushes a grain with under 1 % of its weight
    assert scene.fiber_injection_rate > 500  # fed faster than a 3.5 d orifice passes grains (about 300 a second)


def test_the_hopper_is_steeper_than_the_angle_of_repose_and_the_flat_bottom_shallower_at_every_ratio():
    for ratio in (2.5, 2.75, 3.0, 3.25):
        assert 32 < bottom_angle(silo_scene(ratio)) < 35  # the hopper of studies/results/silo
        assert bottom_angle(silo_scene(ratio, taper_length=FLAT_TAPER)) < GLASS_REPOSE_ANGLE - 2


def test_avalanches_are_the_grains_passed_between_clogs_and_each_clog_is_blown_open():
    scene, rule = silo_scene(3.0), ClogRule(quiet_time=0.05)
    reporter, engine = Avalanches(scene, rule, wanted=2), Commands()
    reporter.started(engine)
    feed(reporter, [row(0, 0, backlog=0)] * 3)  # filling
    reporter.observed(0.03, row(0, 0, backlog=5))  # full: blown once, the first avalanche starts
    assert reporter.full_at == 0.03 and len(engine.sent) == 1
    feed(reporter, [row(p, 1) for p in range(1, 11)], start=0.04)  # 10 grains pass in 0.1 s
    feed(reporter, [row(10, 40)] * 4, start=0.14)  # quiet 0.03 s: not yet a clog
    assert reporter.sizes == []
    feed(reporter, [row(10, 40)] * 3, start=0.18)  # quiet 0.05 s with an arch held: a clog
    assert reporter.sizes == [10] and len(engine.sent) == 2 and not reporter.stop_run
    blow = engine.sent[-1]
    low = scene.geometry.throat_start - rule.blow_height * scene.geometry.restriction_diameter
    assert blow[0].startswith(f"region clog_blow block {low:.17g} ")
    assert blow[2].startswith(f"velocity clog_blow set {-0.3:.17g} ")
    feed(reporter, [row(10 + p, 1) for p in range(1, 4)], start=0.21)
    feed(reporter, [row(13, 2)] * 10, start=0.24)  # quiet, but no arch held (two grains): an empty hopper
    assert reporter.sizes == [10]
    feed(reporter, [row(13, 3)] * 2, start=0.34)  # quiet since 0.24: a clog at once
    assert reporter.sizes == [10, 3] and reporter.stop_run
    assert reporter.metadata()["avalanches"]["sizes"] == [10, 3]


def test_a_clog_while_the_silo_fills_is_blown_but_not_counted():
    reporter, engine = Avalanches(silo_scene(2.5), ClogRule(quiet_time=0.05)), Commands()
    reporter.started(engine)
    feed(reporter, [row(2, 50, backlog=0)] * 8)
    assert reporter.unmeasured_clogs == 1 and reporter.sizes == [] and len(engine.sent) == 1
    assert not reporter.stop_run  # no avalanche wanted: the run's max_time ends it
