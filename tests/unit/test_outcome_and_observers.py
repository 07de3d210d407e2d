"""Outcome criteria on synthetic time series; observers and injection on synthetic fibers."""

import numpy as np
import pytest

from fiberdesign import Scene
from fiberdesign.injection import CLEARANCE, Injector
from fiberdesign.observers import clusters, fiber_state, observe
from fiberdesign.outcome import OutcomeCriteria, OutcomeTracker

C = OutcomeCriteria(plug_fibers=3, hold_time=0.02, clear_time=0.02, confirm_time=0.1, quiet_outlet=False,
                     quiet_end=False, full_pipe=False)  # the campaign rule; the other readings on where tested
DT = 0.001


def _feed(held_of_t, t_end, injection_time=1.0, present=lambda t: 5):
    tracker = OutcomeTracker(C)
    t = 0.0
    while t < t_end - 1e-12:
        t += DT
        tracker.update(t, held_of_t(t), injecting=t < injection_time, present=present(t))
        if tracker.decided:
            break
    return tracker, t


def test_never_held_is_none():
    tracker, _ = _feed(lambda t: 2, 0.5)  # two held fibers are not a plug
    assert tracker.outcome == "none" and tracker.bridged_at is None


def test_a_plug_that_holds_while_fibers_arrive_is_permanent_and_stops_early():
    tracker, t = _feed(lambda t: 0 if t < 0.2 else 5, 1.0)
    assert tracker.outcome == "permanent" and tracker.decided
    assert tracker.bridged_at == pytest.approx(0.2, abs=DT)
    assert t == pytest.approx(0.2 + C.confirm_time, abs=2 * DT)
    assert tracker.fibers_in_plug == 5


def test_a_plug_that_clears_is_temporary():
    tracker, _ = _feed(lambda t: 4 if 0.1 <= t < 0.15 else 0, 0.6)
    assert tracker.outcome == "temporary"
    assert tracker.bridged_at == pytest.approx(0.1, abs=DT) and tracker.cleared_at == pytest.approx(0.15, abs=DT)


def test_a_blip_shorter_than_the_hold_time_is_no_plug():
    tracker, _ = _feed(lambda t: 4 if 0.1 <= t < 0.11 else 0, 0.4)
    assert tracker.outcome == "none"


def test_empty_pipe_after_injection_decides_none():
    tracker, t = _feed(lambda t: 0, 2.0, injection_time=0.3, present=lambda t: 0 if t > 0.35 else 3)
    assert tracker.decided and tracker.outcome == "none" and t == pytest.approx(0.351, abs=DT)


def test_a_plug_holding_every_fiber_left_after_injection_decides_permanent():
    # injection ends at 0.3 s with 5 fibers held and 2 still moving; they join the plug at 0.5 s
    tracker, t = _feed(lambda t: 0 if t < 0.25 else (5 if t < 0.5 else 7), 3.0, injection_time=0.3,
                       present=lambda t: 7)
    assert tracker.decided and tracker.outcome == "permanent"
    assert t == pytest.approx(0.5, abs=2 * DT)  # not before the stragglers are held


def test_a_plug_with_fibers_still_moving_after_injection_waits_for_the_end():
    tracker, t = _feed(lambda t: 0 if t < 0.25 else 5, 1.0, injection_time=0.3, present=lambda t: 7)
    assert not tracker.decided and tracker.outcome == "permanent" and t == pytest.approx(1.0, abs=DT)


def _feed_passing(criteria, held_of_t, passed_of_t, t_end=1.0, injection_time=1.0, window=0.1):
    tracker = OutcomeTracker(criteria, end_window=window)
    t = 0.0
    while t < t_end - 1e-12:
        t += DT
        tracker.update(t, held_of_t(t), injecting=t < injection_time - 1e-12, present=20, passed=passed_of_t(t))
        if tracker.decided:
            break
    return tracker, t


def test_a_quiet_outlet_rule_confirms_only_a_plug_that_nothing_passes():
    """A plug held 0.2-0.35 s that a fiber passes at 0.25 s, and another from 0.4 s that nothing passes: the
    default rule confirms the first at 0.3 s; with quiet_outlet only the second, at 0.5 s (0.1 s held)."""
    def held(t):
        return 5 if 0.2 <= t < 0.35 or t >= 0.4 else 0

    def passed(t):
        return int(t >= 0.25)

    default, t_default = _feed_passing(C, held, passed)
    quiet, t_quiet = _feed_passing(OutcomeCriteria(**{**C.as_dict(), "quiet_outlet": True}), held, passed)
    assert default.outcome == quiet.outcome == "permanent"
    assert t_default == pytest.approx(0.3, abs=2 * DT) and t_quiet == pytest.approx(0.5, abs=2 * DT)


def test_the_end_of_injection_reads_a_leaking_plug_as_not_blocking():
    """The definition (issue 21): at the end of injection a plug blocks when it is bridged and no fiber passed
    over the end window (0.1 s here). A plug held from 0.5 s to the end that a fiber passes at 0.95 s does not
    block: the default rule still calls it permanent (confirmed at 0.6 s, but fed to the end here with a
    confirm time longer than the run); quiet_end calls it temporary, decided at the end of injection."""
    def held(t):
        return 0 if t < 0.5 else 8

    never = OutcomeCriteria(**{**C.as_dict(), "confirm_time": 5.0})
    tracker, _ = _feed_passing(never, held, lambda t: int(t >= 0.95))
    assert tracker.blocking_at_end is False and tracker.outcome == "permanent"
    strict, t = _feed_passing(OutcomeCriteria(**{**never.as_dict(), "quiet_end": True}), held, lambda t: int(t >= 0.95))
    assert strict.outcome == "temporary" and strict.decided and t == pytest.approx(1.0, abs=DT)
    quiet, _ = _feed_passing(OutcomeCriteria(**{**never.as_dict(), "quiet_end": True}), held, lambda t: int(t >= 0.85))
    assert quiet.blocking_at_end is True and quiet.outcome == "permanent"  # passed before the window


def test_the_end_window_belongs_to_the_definition_not_to_the_rule():
    """One window for every rule (the label study measured the rules against it): END_QUIET_TIME, or the
    time WINDOW_FIBERS fibers take to be injected when longer, at most the injection; it takes the scene
    only, so a 0.3 s rule reads a run's end with the same window as the 0.1 s one."""
    from fiberdesign.outcome import END_QUIET_TIME, WINDOW_FIBERS, end_window

    scene = Scene()
    rate, injection = scene.fiber_injection_rate, scene.operation.injection_time
    assert end_window(scene) == pytest.approx(min(injection, max(END_QUIET_TIME, WINDOW_FIBERS / rate)))
    slow = scene.replace(operation__fiber_loading=scene.operation.fiber_loading * 20 / rate)  # 20 fibers/s
    assert slow.fiber_injection_rate == pytest.approx(20, rel=1e-6)
    assert end_window(slow) == pytest.approx(min(slow.operation.injection_time, WINDOW_FIBERS / 20))
    brief = scene.replace(operation__injection_time=0.05)
    assert end_window(brief) == pytest.approx(0.05)


def test_a_full_pipe_confirms_a_bridged_plug_at_once_and_only_a_bridged_one():
    """With full_pipe, a bridged plug is confirmed at the first observation at which a fiber due found no room
    (backlog > 0) while injecting, long before confirm_time; a backlog with no plug confirms nothing; the
    rule needs the backlog at every update."""
    from fiberdesign import InputError

    rule = OutcomeCriteria(**{**C.as_dict(), "confirm_time": 5.0, "full_pipe": True})
    tracker, t = OutcomeTracker(rule), 0.0
    while not tracker.decided and t < 1.0:
        t += DT
        tracker.update(t, 0 if t < 0.3 else 8, injecting=True, present=20, backlog=int(t >= 0.2 and t < 0.25
                                                                                         or t >= 0.5))
    assert tracker.decided and tracker.outcome == "permanent" and t == pytest.approx(0.5, abs=DT)
    with pytest.raises(InputError, match="backlog"):
        OutcomeTracker(rule).update(0.1, 5, injecting=True, present=5)


def test_a_quiet_rule_needs_the_fibers_passed_and_the_end_window():
    from fiberdesign import InputError

    quiet = OutcomeCriteria(quiet_outlet=True, full_pipe=False)
    with pytest.raises(InputError, match="end_window"):
        OutcomeTracker(quiet)
    with pytest.raises(InputError, match="passed"):
        OutcomeTracker(quiet, end_window=0.1).update(0.1, 5, injecting=True, present=5)


def _chain(start, direction, n=5, spacing=1.0):
    return np.asarray(start) + np.arange(n)[:, None] * spacing * np.asarray(direction, float)


def test_clusters_join_touching_fibers_only():
    a = _chain([0, 0, 0], [1, 0, 0])
    b = _chain([4.0, 1.02, 0], [0, 1, 0])  # its first sphere touches a's last (1.02 d apart, within 1.05 d)
    c = _chain([20, 0, 0], [1, 0, 0])
    x = np.vstack([a, b, c])
    mol = np.repeat([7, 3, 9], 5)
    ids, centres, speeds, index = fiber_state(x, np.zeros_like(x), mol)
    labels = clusters(x, index, len(ids), diameter=1.0)
    by_id = dict(zip(ids, labels))
    assert by_id[7] == by_id[3] != by_id[9]
    assert centres[list(ids).index(9)] == pytest.approx([22, 0, 0])


def test_observe_counts_held_fibers_in_the_plug_zone():
    scene = Scene()
    x0 = scene.geometry.taper_start
    d = scene.fiber.diameter
    still = _chain([x0 + 0.002, 0, 0], [0, 1, 0], spacing=d)
    moving = _chain([x0 + 0.004, 0, 0.004], [0, 1, 0], spacing=d)
    upstream = _chain([x0 - 0.02, 0, 0], [0, 1, 0], spacing=d)
    x = np.vstack([still, moving, upstream])
    v = np.zeros_like(x)
    v[5:10, 0] = 3.0
    row = observe(scene, x, v, np.repeat([1, 2, 3], 5), hold_speed=0.1)
    assert row["fibers_present"] == 3 and row["fibers_in_zone"] == 2 and row["fibers_held"] == 2 - 1


def test_injector_places_fibers_inside_the_pipe_without_overlap():
    scene = Scene()
    injector = Injector(scene, np.random.default_rng(0))
    assert injector.due(0.01) == int(scene.fiber_injection_rate * 0.01)
    centres, directions = injector.place(8, np.zeros((0, 3)))
    assert len(centres) == 8
    spheres = np.concatenate([c + injector.offsets[:, None] * u for c, u in zip(centres, directions)])
    R = scene.geometry.pipe_diameter / 2
    assert np.hypot(spheres[:, 1], spheres[:, 2]).max() <= R - scene.fiber.diameter / 2
    assert spheres[:, 0].min() >= scene.domain_start
    n = scene.fiber.spheres
    gaps = np.linalg.norm(spheres[:, None] - spheres[None], axis=-1)
    other = np.repeat(np.arange(8), n)[:, None] != np.repeat(np.arange(8), n)[None]
    assert gaps[other].min() >= CLEARANCE * scene.fiber.diameter
    assert injector.due(0.01) == 0  # 8 placed, fewer were due
    assert injector.due(5.0) == int(scene.fiber_injection_rate * scene.operation.injection_time) - 8


def test_a_full_entrance_makes_every_due_fiber_wait_after_the_first_without_room():
    """Behind a plug that reaches the entrance the slab is full: the first fiber that finds no room in
    ATTEMPTS tries ends the injection, the rest wait (backlog), and no further placement is tried."""
    from fiberdesign.injection import ATTEMPTS

    scene = Scene()
    injector = Injector(scene, np.random.default_rng(0))
    d = scene.fiber.diameter
    R = scene.geometry.pipe_diameter / 2
    g = np.arange(-R, R + d, d / 2)
    xs = np.arange(scene.domain_start, scene.domain_start + 2 * scene.fiber.length, d / 2)
    full = np.array(np.meshgrid(xs, g, g, indexing="ij")).reshape(3, -1).T
    full = full[np.hypot(full[:, 1], full[:, 2]) <= R]

    class Counting:  # the generator, counting the orientations drawn (one per placement tried)
        def __init__(self, rng):
            self.rng, self.orientations = rng, 0

        def normal(self, *args, **kwargs):
            self.orientations += 1
            return self.rng.normal(*args, **kwargs)

        def __getattr__(self, name):
            return getattr(self.rng, name)

    injector.rng = Counting(injector.rng)
    centres, _ = injector.place(50, full)
    assert len(centres) == 0 and injector.backlog == 50 and injector.injected == 0
    assert injector.rng.orientations == ATTEMPTS  # one fiber's tries, not fifty's


def test_flocs_pack_fibers_in_the_paper_floc_diameter_without_overlap():
    """Eq. 8 (Switzer): D_floc = L/2 (1 + N/c), N = 2/3 phi c²; fibers' centres inside it, no overlaps."""
    scene = Scene().replace(operation__injection_mode="flocs")
    c = scene.fiber.length / scene.fiber.diameter
    N = 2 / 3 * (scene.operation.fiber_loading / scene.fiber.density) * c**2
    assert scene.floc_diameter == pytest.approx(scene.fiber.length / 2 * (1 + N / c))
    injector = Injector(scene, np.random.default_rng(3))
    assert injector.floc_size >= 3
    centres, directions = injector.place_floc(np.zeros((0, 3)))
    middle = np.array([scene.domain_start + scene.floc_diameter / 2 + scene.fiber.length / 2, 0, 0])
    assert np.linalg.norm(centres - middle, axis=1).max() <= scene.floc_diameter / 2
    spheres = np.concatenate([p + injector.offsets[:, None] * u for p, u in zip(centres, directions)])
    n = scene.fiber.spheres
    owner = np.repeat(np.arange(len(centres)), n)
    gaps = np.linalg.norm(spheres[:, None] - spheres[None], axis=-1)
    assert gaps[owner[:, None] != owner[None]].min() >= CLEARANCE * scene.fiber.diameter
    assert not injector.flocs_due(0.0) and injector.flocs_due(injector.floc_size / injector.rate + len(centres) / injector.rate)


def test_pressure_signal_reads_plateau_as_permanent_and_peak_then_fall_as_temporary():
    """The experiments' reading (paper Figs. 15-16) on synthetic curves over a 100 kPa baseline: a rise to
    300 kPa that stays (permanent, rose when it first passed 125 kPa); a rise to 300 kPa that falls back to
    110 kPa (temporary); spikes of 10 % as single fibers pass (none); bad input named."""
    import numpy as np

    from fiberdesign import InputError
    from fiberdesign.outcome import pressure_outcome

    t = np.linspace(0, 1, 101)
    plateau = 100e3 + 200e3 / (1 + np.exp(-(t - 0.4) / 0.03))
    read = pressure_outcome(t, plateau, 100e3)
    assert read["outcome"] == "permanent"
    assert read["rose_at_s"] == pytest.approx(t[np.argmax(plateau > 125e3)])
    assert 0.3 < read["rose_at_s"] < 0.4
    peak = 100e3 + 200e3 * np.exp(-(((t - 0.4) / 0.1) ** 2)) + 10e3 * (t > 0.4)
    read = pressure_outcome(t, peak, 100e3)
    assert read["outcome"] == "temporary" and read["peak_at_s"] == pytest.approx(0.4, abs=0.011)
    spikes = 100e3 + 10e3 * (np.arange(101) % 10 == 0)
    assert pressure_outcome(t, spikes, 100e3)["outcome"] == "none"
    with pytest.raises(InputError, match="baseline"):
        pressure_outcome(t, plateau, 0.0)
    with pytest.raises(InputError, match="pressure_drop"):
        pressure_outcome(t, plateau[:-1], 100e3)


def test_largest_bond_strain_reads_the_most_stretched_bond_of_any_fiber():
    from fiberdesign.observers import largest_bond_strain

    a = _chain([0, 0, 0], [1, 0, 0], spacing=1.0)
    b = _chain([0, 5, 0], [1, 0, 0], spacing=1.0)
    b[3:] += [0.2, 0, 0]  # one bond of b stretched by 20 %
    a[1:] -= [0.05, 0, 0]  # one bond of a compressed by 5 %
    x, mol = np.vstack([a, b]), np.repeat([1, 2], 5)
    assert largest_bond_strain(x, mol, rest_length=1.0) == pytest.approx(0.2)
    assert largest_bond_strain(a, np.repeat([1], 5), rest_length=1.0) == pytest.approx(0.05)
    # the gap between the last sphere of a and the first of b is not a bond; nor is anything for particles
    assert largest_bond_strain(x, mol, rest_length=0.0) == 0.0
    assert largest_bond_strain(x[:1], mol[:1], rest_length=1.0) == 0.0


def test_cluster_labels_are_scipys_connected_components():
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from fiberdesign.observers import _components

    rng = np.random.default_rng(2)
    for n, m in [(50, 30), (2000, 3000), (1, 0), (5, 10)]:
        a, b = rng.integers(0, n, m), rng.integers(0, n, m)
        mine = _components(a, b, n)
        count, ref = connected_components(coo_matrix((np.ones(m), (a, b)), shape=(n, n)), directed=False)
        assert len(set(zip(mine, ref))) == len(set(mine)) == count  # the same partition


def test_a_two_way_run_has_one_verdict_and_shows_both_readings():
    """outcome.VERDICT_RULE: the fibers' outcome is the run's; the pressure signal is shown beside it and a
    disagreement is named, in the record and in the run's summary line."""
    import pandas as pd

    from fiberdesign.outcome import VERDICT_RULE, two_way_verdict
    from fiberdesign.run import RunResult

    verdict = two_way_verdict("permanent", "temporary")
    assert verdict == {"outcome": "permanent", "fibers": "permanent", "pressure_signal": "temporary",
                       "agree": False, "rule": VERDICT_RULE}
    result = RunResult("permanent", 0.4, 7, pd.DataFrame(), Scene(), {"two_way": {"verdict": verdict}})
    assert result.summary().startswith("outcome permanent (pressure signal: temporary, differs: the outcome is "
                                       "the fibers')")
    assert "pressure signal" not in RunResult("none", None, 0, pd.DataFrame(), Scene(), {}).summary()


def test_one_vocabulary_formed_a_plug_and_ends_plugged():
    """A run formed a plug when temporary or permanent, ends plugged when permanent: the dataset's label
    ("bridged", what P(bridge) is the chance of) is ends_plugged, for single outcomes and columns alike."""
    import pandas as pd

    from fiberdesign.outcome import OUTCOMES, ends_plugged, formed_plug

    column = pd.Series(list(OUTCOMES) + ["failed"])
    assert formed_plug(column).tolist() == [False, True, True, False]
    assert ends_plugged(column).tolist() == [False, False, True, False]
    assert [ends_plugged(o) for o in OUTCOMES] == [False, False, True]
