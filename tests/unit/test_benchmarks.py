"""The benchmarks' own logic: Pareto front, settings, stability verdicts, the hang budget."""

import importlib.util
import json
import sys
from pathlib import Path

import pandas as pd
import pytest

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"


def _load(name):
    spec = importlib.util.spec_from_file_location(f"bench_{name}", BENCHMARKS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_pareto_front_keeps_exactly_the_undominated_settings():
    tve = _load("time_vs_error")
    cost = [1.0, 0.5, 0.5, 0.2, 2.0, 0.2]
    error = [0.1, 0.1, 0.3, 0.4, 0.0, 0.4]
    # 0 is beaten by 1 (cheaper, as good); 2 by 1; 5 ties 3 and both stay
    assert tve.pareto_mask(cost, error).tolist() == [False, True, False, True, True, True]


def test_time_vs_error_settings_change_only_their_knob():
    from fiberdesign import Scene
    from fiberdesign.scene import PRESETS

    tve = _load("time_vs_error")
    scene = Scene()
    assert tve.setting_scene(scene, "drag every 5").numerics.drag_interval == 5
    assert tve.setting_scene(scene, "drag every 5").numerics.timestep_safety == scene.numerics.timestep_safety
    assert tve.setting_scene(scene, "7 spheres").fiber.spheres == 7
    fast = tve.setting_scene(scene, "fast").numerics
    assert fast.preset == "fast" and fast.timestep_safety == PRESETS["fast"]["timestep_safety"]
    fine = tve.setting_scene(scene, "fine").numerics
    assert fine.timestep_safety == scene.numerics.timestep_safety / 2 and fine.flow_resolution == 2


def test_time_vs_error_sweep_base_is_written_out_not_a_preset():
    """The sweep's base keeps its numerics when a preset moves (issue 23 re-chose them from this sweep)."""
    from fiberdesign.surrogate.plan import SamplingPlan

    tve = _load("time_vs_error")
    plan = SamplingPlan.from_toml(Path(__file__).resolve().parents[2] / "data" / "campaign" / "plan.toml")
    numerics = tve.sweep_base(plan).numerics
    assert numerics.preset == "custom"
    assert {name: getattr(numerics, name) for name in tve.SWEEP_BASE} == tve.SWEEP_BASE
    assert tve.setting_scene(tve.sweep_base(plan), tve.BASE) == tve.sweep_base(plan)


def test_every_setting_of_the_sweeps_makes_a_valid_scene():
    """A setting that stacks a knob on a preset which fixes it is refused by the scene (it stopped the sweep once,
    when fast took the inertia): every named setting of both sweeps must build."""
    from fiberdesign import Scene

    tve, cheapest = _load("time_vs_error"), _load("cheapest_setting")
    for name in tve.SETTINGS:
        tve.setting_scene(Scene(), name)
    for name in cheapest.SETTINGS:
        cheapest.with_setting(Scene(), name)


def test_time_vs_error_two_way_family_changes_the_coupling_interval_on_balanced():
    from fiberdesign import Scene
    from fiberdesign.scene import PRESETS

    tve = _load("time_vs_error")
    scene = Scene()
    two_way = [n for n in tve.SETTINGS if tve.is_two_way(n)]
    assert tve.TWO_WAY_REFERENCE in two_way and not tve.is_two_way(tve.TWO_WAY_BASE)
    for name in two_way:
        n = tve.setting_scene(scene, name).numerics
        assert n.coupling == "two-way" and n.preset == "balanced"
        assert n.timestep_safety == PRESETS["balanced"]["timestep_safety"]
        assert n.coupling_interval == int(name.split()[-1]) and n.coupling_interval % n.drag_interval == 0
    # the reference exchanges at every drag evaluation, the finest the balanced preset allows
    assert tve.setting_scene(scene, tve.TWO_WAY_REFERENCE).numerics.coupling_interval == PRESETS["balanced"][
        "drag_interval"]


def _runs(statuses, multipliers=(0.5, 1, 2, 3, 5)):
    return pd.DataFrame([{"corner": 0, "name": "c", "multiplier": m, "status": s, "cause": "" if s == "completed"
                          else "runaway velocity", "controlling_limit": "travel", "auto_timestep_s": 1e-6,
                          "largest_bond_strain": 0.01} for m, s in zip(multipliers, statuses)])


def test_stability_limit_is_the_last_multiplier_before_the_first_failure():
    st = _load("stability")
    row = st.corner_table(_runs(["completed", "completed", "unstable", "completed", "unstable"])).iloc[0]
    assert row.empirical_limit_x_auto == 1  # x3 completing after x2 failed does not raise the limit
    assert row.auto_within_limit and row.auto_at_least_half_limit and not row.limit_is_lower_bound
    assert row.first_failure == "x2 unstable: runaway velocity"
    row = st.corner_table(_runs(["completed"] * 5)).iloc[0]
    assert row.empirical_limit_x_auto == 5 and row.limit_is_lower_bound and not row.auto_at_least_half_limit
    row = st.corner_table(_runs(["completed", "unstable", "unstable", "unstable", "unstable"])).iloc[0]
    assert row.empirical_limit_x_auto == 0.5 and not row.auto_within_limit


def test_a_run_past_its_wall_budget_is_killed_and_recorded_as_a_hang(tmp_path, monkeypatch):
    st = _load("stability")
    monkeypatch.setattr(st, "__file__", str(tmp_path / "sleeper.py"))
    (tmp_path / "sleeper.py").write_text("import time\ntime.sleep(30)\n")
    folder = tmp_path / "run"
    folder.mkdir()
    record = st.launch(folder, budget=1.0)
    assert record["status"] == "hang" and "1 s" in record["cause"] and record["wall_time_s"] < 10
    assert json.loads((folder / st.RESULT).read_text())["status"] == "hang"  # kept: a rerun does not retry it


def test_stability_corners_cover_the_issue_grid():
    st = _load("stability")
    corners = st.corner_scenes()
    assert len(corners) == 1 + 2**4
    scenes = [s for _, s in corners[1:]]
    assert {s.fluid.viscosity for s in scenes} == {0.0005, 1.0}
    assert {s.operation.mass_flow_rate for s in scenes} == {0.01, 5.0}
    assert {s.fiber.youngs_modulus for s in scenes} == {0.1e6, 500e6}
    assert {s.fiber.cohesion for s in scenes} == {0.0, 100.0}
    assert {s.operation.fiber_loading for s in scenes} == {60.0}
    assert all(s.fiber.stiffness_calibration == 1 for s in scenes)


@pytest.mark.parametrize("name", ["time_vs_error", "stability", "overhead", "held_drag"])
def test_benchmark_scripts_document_their_command(name):
    module = _load(name)
    assert f"python benchmarks/{name}.py" in module.__doc__


def test_overhead_reads_lammps_timing_table():
    overhead = _load("overhead")
    log = """Loop time of 1.2 on 1 procs for 2000 steps with 330 atoms

MPI task timing breakdown:
Section |  min time  |  avg time  |  max time  |%varavg| %total
---------------------------------------------------------------
Pair    | 0.1        | 0.1        | 0.1        |   0.0 |  8.33
Bond    | 0.6        | 0.6        | 0.6        |   0.0 | 50.00
Neigh   | 0.2        | 0.2        | 0.2        |   0.0 | 16.67
Modify  | 0.3        | 0.3        | 0.3        |   0.0 | 25.00

Nlocal:            330 ave         330 max         330 min
"""
    assert overhead.parse_timing_table("an earlier table\nMPI task timing breakdown:\n" + log) == {
        "pair": 8.33, "bond": 50.0, "neigh": 16.67, "modify": 25.0}
    assert overhead.parse_timing_table(log.replace("| 0.3        |   0.0", "| 0.4        |   0.0"), column=2) == {
        "pair": 0.1, "bond": 0.6, "neigh": 0.2, "modify": 0.3}  # the mean over the ranks, not the max


def test_cheapest_setting_runs_presets_by_name():
    from fiberdesign import Scene
    from fiberdesign.scene import PRESETS

    cheapest = _load("cheapest_setting")
    fast = cheapest.with_setting(Scene(), "fast").numerics
    assert fast.preset == "fast" and fast.timestep_safety == PRESETS["fast"]["timestep_safety"]
    assert cheapest.with_setting(Scene(), "safety 0.3").numerics.timestep_safety == 0.3


@pytest.mark.parametrize("n, p", [(12, 0.08), (30, 0.55), (30, 0.93), (5, 0.5)])
def test_holdout_predictive_interval_of_one_refit_is_the_binomial_central_interval(n, p):
    """Reference: scipy.stats.binom.interval(0.95, n, p), the central 95 % interval of k (exact, integers);
    many refits at one P are one refit; refits spread over P widen it."""
    import numpy as np
    from scipy.stats import binom

    holdout = _load("holdout")
    low, high = binom.interval(0.95, n, p)
    assert holdout.predictive_interval(n, np.array([p])) == (int(low), int(high))
    assert holdout.predictive_interval(n, np.full(50, p)) == (int(low), int(high))
    wide = holdout.predictive_interval(n, np.linspace(max(p - 0.3, 0.01), min(p + 0.3, 0.99), 50))
    assert wide[0] <= low and wide[1] >= high
    if n >= 12:  # five seeds have too few counts for a 0.3 spread of P to move both ends
        assert wide != (int(low), int(high))


def test_holdout_scores_are_the_log_loss_and_brier_of_the_runs_behind_each_cell():
    """Reference: sklearn.metrics.log_loss and brier_score_loss on the runs spelt out one by one (tolerance
    1e-12)."""
    from sklearn.metrics import brier_score_loss, log_loss

    holdout = _load("holdout")
    k, n, p = [3, 0, 8], [8, 4, 8], [0.3, 0.1, 0.9]
    y = [1] * 3 + [0] * 5 + [0] * 4 + [1] * 8
    q = [0.3] * 8 + [0.1] * 4 + [0.9] * 8
    scores = holdout.held_out_scores(k, n, p)
    assert scores["held_out_log_loss"] == pytest.approx(log_loss(y, q), abs=1e-12)
    assert scores["held_out_brier"] == pytest.approx(brier_score_loss(y, q), abs=1e-12)
