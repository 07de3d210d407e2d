"""The study scripts' bookkeeping on synthetic runs: Table 3 trend signs, Fig. 14 least loading."""

import importlib.util
import json
import math
import shutil
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

STUDIES = Path(__file__).resolve().parents[2] / "studies"
sys.path.insert(0, str(STUDIES))  # the scripts import their shared helpers as the scripts do


def _load(name):
    spec = importlib.util.spec_from_file_location(name, STUDIES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


table3 = _load("table3")
fig14 = _load("fig14")
statistics = _load("bridging_statistics")


def _runs(levels):
    """levels: {(factor, level): [(outcome, fibers_before_bridging), ...]}"""
    return pd.DataFrame([{"factor": f, "level": lv, "outcome": o, "fibers_before_bridging": n}
                         for (f, lv), runs in levels.items() for o, n in runs])


def test_trend_verdicts_need_a_significant_exact_test():
    none, perm, temp = ("none", 400), ("permanent", 20), ("temporary", 30)
    runs = _runs({("base", "base"): [none, perm],
                  # stiffness: 0/6 against 6/6 permanent (Fisher p = 0.0022): a clear rise, agrees
                  ("fiber stiffness", "low"): [none] * 6, ("fiber stiffness", "high"): [perm] * 6,
                  # rate: the same numbers the wrong way round: opposes
                  ("flow rate", "low"): [none] * 6, ("flow rate", "high"): [perm] * 6,
                  # loading: 0/3 against 3/3 cannot be significant (p = 0.1)
                  ("fiber loading", "low"): [none] * 3, ("fiber loading", "high"): [perm] * 3,
                  ("viscosity", "low"): [("failed", None)], ("viscosity", "high"): [perm],
                  # plugs that clear are counted apart, not as the tendency
                  ("cohesion", "high"): [temp, temp]})
    table = table3.trend_table(runs).set_index("factor")
    assert table.loc["fiber stiffness", "verdict"] == "agrees"
    assert table.loc["fiber stiffness", "p_value"] == pytest.approx(2 / 924)  # 2 of C(12, 6) tables
    assert table.loc["fiber stiffness", "plugs_per_1000_fibers_high"] == 50.0
    assert table.loc["flow rate", "verdict"] == "opposes"
    assert table.loc["fiber loading", "verdict"] == "not resolved"
    assert table.loc["fiber loading", "p_value"] == pytest.approx(0.1)
    assert table.loc["viscosity", "runs_low"] == 0 and table.loc["viscosity", "verdict"] == "not resolved"
    assert table.loc["cohesion", "low"] == 0.5  # off is the base level
    assert table.loc["cohesion", "high"] == 0.0 and table.loc["cohesion", "any_plug_high"] == 1.0


def test_least_loading_is_where_every_higher_loading_bridges():
    cells = pd.DataFrame({"rate": [1.0] * 5 + [2.0] * 3, "loading": [5, 10, 15, 20, 30, 10, 20, 30],
                          "bridges": [True, False, True, True, True, False, False, False]})
    assert fig14.least_loading(cells, 1.0) == 15  # the lone plug at 5 g/L does not count
    assert math.isnan(fig14.least_loading(cells, 2.0))
    by_diameter = cells.rename(columns={"rate": "restriction_diameter_in"})  # the geometry study's ladders
    assert fig14.least_loading(by_diameter, 1.0, "restriction_diameter_in") == 15


def test_half_chance_loading_inverts_the_constant_hazard_model():
    hazard, loading = statistics.half_chance_loading(plugs=2, exposure=400.0, fibers_per_loading=26.6)
    assert hazard == 2 / 400
    assert 1 - math.exp(-hazard * 26.6 * loading) == pytest.approx(0.5)
    assert math.isnan(statistics.half_chance_loading(0, 500.0, 26.6)[1])


def test_hazard_interval_is_the_exact_poisson_interval():
    low, high = statistics.hazard_interval(8, 4000.0)
    assert low * 4000 == pytest.approx(3.454, abs=1e-3) and high * 4000 == pytest.approx(15.763, abs=1e-3)
    assert statistics.hazard_interval(0, 100.0)[0] == 0.0


def test_exposure_runs_to_the_plug_that_held(tmp_path):
    """A run that plugged at 0.2 s, cleared, and plugged for good at 0.5 s: the permanent plug's
    exposure counts the fibers that had entered by 0.5 s, the first plug's by 0.2 s."""
    from fiberdesign import Scene
    from fiberdesign.batch import summary_row
    from fiberdesign.run import RunResult

    series = pd.DataFrame({"time": [0.1 * i for i in range(7)], "fibers_injected": [10 * i for i in range(7)]})
    meta = {"wall_time_s": 1.0, "simulated_time_s": 0.6, "fibers_injected": 60,
            "events": [("bridged", 0.2), ("cleared", 0.3), ("bridged", 0.5)]}
    RunResult("permanent", 0.2, 12, series, Scene(), meta).save(tmp_path / "run")
    row = summary_row(tmp_path / "run")
    assert (row["fibers_before_bridging"], row["fibers_before_permanent"]) == (20, 50)
    RunResult("temporary", 0.2, 12, series, Scene(), meta).save(tmp_path / "cleared")
    assert summary_row(tmp_path / "cleared")["fibers_before_permanent"] == 60  # never held: every fiber


def test_logistic_half_point_recovers_the_loading_where_half_bridge():
    """Runs drawn exactly from P = 1 / (1 + (15 / c)^3): the fit returns 15 g/L within 5 %."""
    loadings, bridged = [], []
    for c in (5.0, 10.0, 20.0, 40.0):
        n = round(200 / (1 + (15 / c) ** 3))
        loadings += [c] * 200
        bridged += [True] * n + [False] * (200 - n)
    fit = statistics.logistic_half_point(loadings, bridged, resamples=100)
    assert fit["value"] == pytest.approx(15.0, rel=0.05) and fit["slope"] == pytest.approx(3.0, rel=0.1)
    assert fit["low"] < fit["value"] < fit["high"]
    assert math.isnan(statistics.logistic_half_point([5, 10], [True, True], resamples=10)["value"])


def test_logistic_half_point_survives_resamples_too_flat_for_a_float():
    """The E = 180 MPa ladder (4/12, 2/12, 8/12 at 7.5/15/30 g/L): some of its 2000 resamples fit a
    slope so small that exp(-a/b) overflows (it raised OverflowError); they count as out of reach."""
    loadings = [7.5] * 12 + [15.0] * 12 + [30.0] * 12
    bridged = [True] * 4 + [False] * 8 + [True] * 2 + [False] * 10 + [True] * 8 + [False] * 4
    fit = statistics.logistic_half_point(loadings, bridged)
    assert 15.0 < fit["value"] < 30.0 and fit["low"] < fit["value"] < fit["high"]


def test_proportion_error_bars_are_the_exact_interval():
    """Clopper-Pearson for 0/10: [0, 0.308] (standard table value); 5/10: [0.187, 0.813]; n = 0 gives no bar."""
    lower, upper = statistics.proportion_error_bars([0, 5, 0], [10, 10, 0])
    assert lower[0] == 0.0 and upper[0] == pytest.approx(0.308, abs=1e-3)
    assert 0.5 - lower[1] == pytest.approx(0.187, abs=1e-3) and 0.5 + upper[1] == pytest.approx(0.813, abs=1e-3)
    assert lower[2] == upper[2] == 0.0


def _plug_series(end: float, passed_at: list[float], dt: float = 0.001):
    """A run observed every ``dt``: a plug of 12 held fibers from 0.3 s to the end, fibers passing at
    ``passed_at``; the columns the label study reads."""
    import numpy as np

    time = np.arange(0, end + dt / 2, dt)
    held = np.where(time >= 0.3, 12, 0)
    passed = np.array([sum(t >= p for p in passed_at) for t in time])
    return pd.DataFrame({"time": time, "fibers_injected": (time * 200).astype(int), "fibers_passed": passed,
                         "fibers_present": 20, "fibers_held": held})


def test_label_rules_read_a_leaking_plug_as_the_definition_does():
    """Definition (issue 21): permanent = at the end of injection a plug is held and no fiber passes. A plug
    held from 0.3 s to the end (1 s) that a fiber passes every 0.2 s: the campaign rule (held 0.1 s while
    injecting) calls it permanent at 0.4 s; a 0.3 s quiet-outlet rule never confirms it, but still calls it
    permanent for the fibers held at the end; with "and end" that end is read as the definition reads it.
    A plug that holds with a quiet outlet is permanent under every rule."""
    from fiberdesign.outcome import OutcomeCriteria
    from fiberdesign.scene import Scene

    label_rule = _load("label_rule")
    scene = Scene().replace(operation__injection_time=1.0)
    base = label_rule.CAMPAIGN_RULE
    leaking = _plug_series(1.0, passed_at=[0.35, 0.55, 0.75, 0.95])  # a fiber through every 0.2 s
    assert not label_rule.blocking_at_end(leaking, scene, base)
    assert label_rule.replay(leaking, scene, base) == ("permanent", pytest.approx(0.4, abs=2e-3))
    quiet = OutcomeCriteria(confirm_time=0.3, quiet_outlet=True, quiet_end=False, full_pipe=False)
    assert label_rule.replay(leaking, scene, quiet) == ("permanent", None)  # never confirmed, held at the end
    quiet_end = OutcomeCriteria(confirm_time=0.3, quiet_outlet=True, quiet_end=True, full_pipe=False)
    assert label_rule.replay(leaking, scene, quiet_end) == ("temporary", pytest.approx(1.0))  # decided at the end
    holding = _plug_series(1.0, passed_at=[0.1])
    assert label_rule.blocking_at_end(holding, scene, base)
    for criteria in (quiet, quiet_end):
        assert label_rule.replay(holding, scene, criteria) == ("permanent", pytest.approx(0.6, abs=2e-3))


def test_a_full_pipe_decides_where_the_injection_stalls_and_other_rules_stay_unread_before_they_decide():
    """A plug from 0.3 s that fibers pass at 0.35 and 0.55 s fills the pipe at 0.5 s: from then on the fibers
    due find no room (the injected count stalls). The full-pipe rule calls it permanent at the first
    observation with a backlog; the backlog rebuilt from the injected count (a committed table without the
    column) is the recorded one, row for row. Stopped there, the series cannot tell the 0.3 s quiet rule's
    label (fibers passed since the plug formed, so it reads the end of injection): unread, and read_outcome
    refuses it."""
    import numpy as np

    from fiberdesign.scene import Scene

    label_rule = _load("label_rule")
    scene = Scene().replace(operation__injection_time=1.0)
    dt, rate = 0.001, scene.fiber_injection_rate
    series = _plug_series(1.0, passed_at=[0.35, 0.55], dt=dt)
    due = np.floor(rate * np.clip(series.time - dt, 0, 1.0) + 1e-9)
    injected = np.minimum(due, np.floor(rate * 0.5))  # run.py: the injection at t - dt, recorded at t
    series = series.assign(fibers_injected=injected.astype(int), injection_backlog=(due - injected).astype(int))
    rebuilt = label_rule.injection_backlog(series.drop(columns="injection_backlog"), scene)
    assert (rebuilt == series.injection_backlog.to_numpy()).all() and series.injection_backlog.max() > 0
    full_pipe = label_rule.rule_criteria("0.3 s, quiet outlet and end, or a full pipe")
    quiet_end = label_rule.rule_criteria("0.3 s, quiet outlet and end")
    first_backlog = float(series.time[series.injection_backlog > 0].iloc[0])
    assert 0.5 < first_backlog <= 0.5 + dt + 1 / rate + 1e-9  # the next fiber due after the stall
    assert label_rule.replay(series, scene, full_pipe) == ("permanent", pytest.approx(first_backlog))
    assert label_rule.replay(series, scene, quiet_end) == ("permanent", pytest.approx(1.0))  # passed since 0.3 s
    stopped = series[series.time <= 0.6]
    assert label_rule.replay(stopped, scene, full_pipe) == ("permanent", pytest.approx(first_backlog))
    assert label_rule.replay(stopped, scene, quiet_end) == (None, None)
    assert label_rule.blocking_at_end(stopped, scene, label_rule.CAMPAIGN_RULE) is None
    with pytest.raises(ValueError, match="before the rule decides"):
        label_rule.read_outcome(stopped, scene, quiet_end)


def test_one_relabel_rerun_in_sixteen_goes_on_to_the_end_of_injection_chosen_by_run_hash():
    """One in 16 by run hash runs to the end of injection (no stopping rule), every other stops by the chosen
    rule, full pipe included; each phase's check set lies within the one before it (so each stays blind)."""
    relabel = _load("relabel")
    runs = [f"{k:012x}" for k in range(400)]
    checked = [run for run in runs if relabel.rerun_rule(run) is None]
    assert len(checked) == 25 and all(relabel.rerun_rule(r)["full_pipe"] for r in runs if r not in checked)
    everies = [every for _, every, _ in relabel.CHECK_PHASES]
    assert relabel.CHECK_EVERY == everies[-1] and all(int(run, 16) % max(everies) == 0 for run in checked)
    starts = [start for start, _, _ in relabel.CHECK_PHASES]
    assert starts == sorted(starts)
    assert all(later % earlier == 0 or earlier % later == 0 for earlier, later in zip(everies, everies[1:]))


def test_the_early_decision_check_reads_each_early_permanent_against_the_end_and_marks_what_was_blind():
    """A rerun observed to the end of injection that the chosen rule decided early is in the check, with the
    reading that decided it (full pipe when it came before the quiet reading); one decided at the end or not
    observed to the end is not. Blind: the quiet reading after the label study's seen runs, the full-pipe
    reading after its own seen runs and never on a label-study rerun."""
    relabel = _load("relabel")
    chosen, strict = f"decided: {relabel.CHOSEN_RULE}", f"decided: {relabel.STRICT_RULE}"
    rows = [  # run, source, chosen decided, strict decided, chosen label, end blocking
        ("a1", "rerun", 0.5, 0.5, "permanent", "True"),  # quiet reading, blocks: agree, blind
        ("b2", "rerun", 0.4, 0.9, "permanent", "False"),  # full pipe first, leaks at the end: disagree
        ("c3", "rerun", 1.0, 1.0, "temporary", "False"),  # decided at the end: not an early decision
        ("d4", "rerun", 0.5, None, "permanent", ""),  # stopped early: not observed to the end
        ("e5", "label study", 0.3, None, "permanent", "True"),  # full pipe on a label-study rerun: not blind
        ("f6", "label study", 0.6, 0.6, "permanent", "True"),  # quiet, in the quiet rule's seen set
    ]
    done = pd.DataFrame([{"run": r, "studies": "campaign", "source": src, chosen: c, strict: st,
                          f"label: {relabel.CHOSEN_RULE}": label, "end_blocking": end, "injection_time_s": 1.0}
                         for r, src, c, st, label, end in rows])
    check = relabel.early_decision_check(done, seen_full_pipe=set(), seen_quiet={"f6"}).set_index("run")
    assert sorted(check.index) == ["a1", "b2", "e5", "f6"]
    assert list(check.reading[["a1", "b2", "e5", "f6"]]) == ["0.3 s quiet outlet", "full pipe", "full pipe",
                                                              "0.3 s quiet outlet"]
    assert list(check.agree[["a1", "b2", "e5", "f6"]]) == [True, False, True, True]
    assert list(check.blind[["a1", "b2", "e5", "f6"]]) == [True, True, False, False]


def _shipped_copy(tmp_path, outcomes):
    """A data folder with one shipped campaign run of each stored outcome in ``outcomes`` (copied, as stored:
    a folder relabelled by studies/apply_labels.py gets its stored label back in the copy)."""
    repository = STUDIES.parent / "data" / "campaign" / "runs"
    data = tmp_path / "data"
    picked = {}
    for folder in sorted(repository.iterdir()):
        if not (folder / "result.json").exists():
            continue
        record = json.loads((folder / "result.json").read_text())
        stored = record["metadata"].pop("relabelled", {}).get("stored")
        if stored:
            record.update({k: stored[k] for k in ("outcome", "time_to_bridge_s", "fibers_in_plug")})
            record["metadata"]["criteria"] = stored["criteria"]
        outcome = record["outcome"]
        if outcome in outcomes and outcomes.count(outcome) > list(picked.values()).count(outcome):
            shutil.copytree(folder, data / "campaign" / "runs" / folder.name)
            (data / "campaign" / "runs" / folder.name / "result.json").write_text(json.dumps(record, indent=2))
            picked[folder.name] = outcome
        if len(picked) == len(outcomes):
            return data, picked
    raise AssertionError("the shipped campaign lacks the outcomes asked for")


def test_apply_labels_writes_the_rule_of_new_runs_and_keeps_the_stored_values(tmp_path, monkeypatch):
    """studies/apply_labels.py: a stored permanent run whose rerun leaks gets the label of the rule that new
    runs use (read as label_rule.read_outcome reads it), keeps its stored values under metadata.relabelled
    (the first ones, on a second apply), and a run with no rerun refuses the whole apply before any write;
    another rule than the defaults is refused; a stored none run gets its rerun's label too (a rerun is a
    fresh draw: here one that never bridged), stamped with the rule."""
    from fiberdesign.outcome import OutcomeCriteria
    from fiberdesign.scene import Scene

    label_rule, apply_labels = _load("label_rule"), _load("apply_labels")
    data, picked = _shipped_copy(tmp_path, ["permanent", "permanent", "none"])
    permanent = [run for run, outcome in picked.items() if outcome == "permanent"]
    none = next(run for run, outcome in picked.items() if outcome == "none")
    folder = data / "campaign" / "runs" / permanent[0]
    scene = Scene.from_toml(folder / "scene.toml")
    end = scene.operation.injection_time
    leaking = _plug_series(end, passed_at=[end * f for f in (0.4, 0.6, 0.8, 0.95)]).assign(run=permanent[0])
    none_end = Scene.from_toml(data / "campaign" / "runs" / none / "scene.toml").operation.injection_time
    open_pipe = _plug_series(none_end, passed_at=[0.1]).assign(fibers_held=0, run=none)
    relabel = tmp_path / "relabel"
    relabel.mkdir()
    pd.concat([leaking, open_pipe]).to_csv(relabel / "series.csv.gz", index=False)
    pd.DataFrame([{"run": run, "source": "rerun", "failed": "", "rerun_wall_s": 12.0}
                  for run in (permanent[0], none)]).to_csv(relabel / "runs.csv", index=False)
    default = next(name for name in label_rule.RULES if apply_labels.rule_criteria(name) == OutcomeCriteria())
    other = next(name for name in label_rule.RULES if name != default)

    def apply(rule):
        monkeypatch.setattr(sys, "argv", ["apply_labels.py", "--rule", rule, "--data", str(data), "--relabel",
                                          str(relabel), "--label-study", str(tmp_path / "none"), "--out",
                                          str(tmp_path / "out")])
        apply_labels.main()

    before = {run: (data / "campaign" / "runs" / run / "result.json").read_bytes() for run in picked}
    with pytest.raises(SystemExit, match="finish studies/relabel.py"):  # the second permanent has no rerun
        apply(default)
    assert all((data / "campaign" / "runs" / r / "result.json").read_bytes() == b for r, b in before.items())
    shutil.rmtree(data / "campaign" / "runs" / permanent[1])
    with pytest.raises(SystemExit, match="OutcomeCriteria's defaults"):
        apply(other)
    apply(default)
    apply(default)  # again: the stored values stay the first ones
    record = json.loads((folder / "result.json").read_text())
    expected = label_rule.read_outcome(leaking.drop(columns="run"), scene, OutcomeCriteria())
    assert record["outcome"] == expected["outcome"]
    assert record["time_to_bridge_s"] == pytest.approx(expected["time_to_bridge_s"])
    assert record["metadata"]["criteria"] == OutcomeCriteria().as_dict()
    stored = record["metadata"]["relabelled"]["stored"]
    assert stored["outcome"] == "permanent" and stored["criteria"] == json.loads(before[permanent[0]])[
        "metadata"]["criteria"]
    assert record["metadata"]["relabelled"]["rule"] == default
    reread = json.loads((data / "campaign" / "runs" / none / "result.json").read_text())
    assert reread["outcome"] == "none" and reread["metadata"]["criteria"] == OutcomeCriteria().as_dict()
    assert reread["metadata"]["relabelled"]["stored"]["criteria"] == json.loads(before[none])["metadata"][
        "criteria"] and reread["metadata"]["relabelled"]["rerun"]["source"] == "rerun"
    moved = pd.read_csv(tmp_path / "out" / "moved.csv").set_index("run")
    assert sorted(moved.index) == sorted([permanent[0], none])
    assert moved.moved[permanent[0]] == (expected["outcome"] != "permanent") and not moved.moved[none]


def test_apply_labels_on_the_read_prefix_relabels_only_the_runs_before_the_first_unread_one(tmp_path, monkeypatch):
    """--read-prefix: of three campaign runs (run-hash order) whose first and third are reread, only the
    first is relabelled (the third waits for the second: an outcome-blind prefix), and the relabel still
    reads the first one's stored outcome, not its applied label."""
    from fiberdesign.outcome import OutcomeCriteria
    from fiberdesign.scene import Scene

    label_rule, apply_labels, relabel = _load("label_rule"), _load("apply_labels"), _load("relabel")
    data, picked = _shipped_copy(tmp_path, ["permanent", "permanent", "permanent"])
    first, second, third = sorted(picked)
    series, rows = [], []
    for run in (first, third):
        end = Scene.from_toml(data / "campaign" / "runs" / run / "scene.toml").operation.injection_time
        series.append(_plug_series(end, passed_at=[0.1]).assign(fibers_held=0, run=run))  # never bridged
        rows.append({"run": run, "source": "rerun", "failed": "", "rerun_wall_s": 12.0})
    tables = tmp_path / "relabel"
    tables.mkdir()
    pd.concat(series).to_csv(tables / "series.csv.gz", index=False)
    pd.DataFrame(rows).to_csv(tables / "runs.csv", index=False)
    default = next(name for name in label_rule.RULES if apply_labels.rule_criteria(name) == OutcomeCriteria())
    before = {run: (data / "campaign" / "runs" / run / "result.json").read_bytes() for run in picked}
    monkeypatch.setattr(sys, "argv", ["apply_labels.py", "--rule", default, "--data", str(data), "--relabel",
                                      str(tables), "--label-study", str(tmp_path / "none"), "--out",
                                      str(tmp_path / "out"), "--read-prefix"])
    apply_labels.main()
    record = json.loads((data / "campaign" / "runs" / first / "result.json").read_text())
    assert record["outcome"] == "none" and record["metadata"]["relabelled"]["stored"]["outcome"] == "permanent"
    assert all((data / "campaign" / "runs" / r / "result.json").read_bytes() == before[r] for r in (second, third))
    assert json.loads((tmp_path / "out" / "applied.json").read_text())["read"] == 1
    assert "read prefix only: 1 of 3 runs" in (tmp_path / "out" / "README.md").read_text()
    to_read, _ = relabel.runs_to_read([data / "campaign"])
    assert set(to_read.outcome) == {"permanent"}  # the stored outcomes, the applied label aside


def test_relabel_reads_the_fig14_study_first_then_every_run_in_hash_order_and_its_prefix_is_outcome_blind():
    """The Fig. 14 study whole first, then every other run in run-hash order whatever it costs or its study;
    the read prefix stops at the first unread run, so that a run read out of turn waits for its turn."""
    relabel = _load("relabel")
    left = pd.DataFrame({
        "run": ["ff", "aa", "cc", "bb", "dd", "ee"],
        "studies": ["campaign", "campaign", "table3_zone", "fig14_zone;table3_zone", "fig14_zone", "table3_zone"],
        "wall_time_s": [5.0, 500.0, 30.0, 50.0, 40.0, 10.0]})
    order = relabel.rerun_order(left)
    assert order == ["bb", "dd", "aa", "cc", "ee", "ff"]
    assert relabel.read_prefix(order, {"bb", "dd", "aa", "ee"}) == ["bb", "dd", "aa"]  # ee waits for cc
    assert relabel.read_prefix(order, {"dd", "aa"}) == [] and relabel.read_prefix(order, set(order)) == order


def test_a_scene_whose_rerun_failed_is_labelled_failed_with_its_cause_and_left_out_of_training(tmp_path,
                                                                                               monkeypatch):
    """A rerun that went unstable with today's code gives its shipped folder no label: outcome "failed", the
    cause under metadata.relabelled.failed, the stored values kept; the full apply goes ahead (every run was
    rerun), the report names the cause, the relabel still reads the stored outcome, and the dataset keeps the
    cause as the run's reason while training leaves it out (not as "labelled by another rule")."""
    from fiberdesign.outcome import OutcomeCriteria
    from fiberdesign.scene import Scene
    from fiberdesign.surrogate.dataset import build_dataset, training_rows

    label_rule, apply_labels, relabel = _load("label_rule"), _load("apply_labels"), _load("relabel")
    data, picked = _shipped_copy(tmp_path, ["none", "permanent"])
    broke = next(run for run, outcome in picked.items() if outcome == "none")
    kept = next(run for run, outcome in picked.items() if outcome == "permanent")
    end = Scene.from_toml(data / "campaign" / "runs" / kept / "scene.toml").operation.injection_time
    tables = tmp_path / "relabel"
    tables.mkdir()
    _plug_series(end, passed_at=[0.1]).assign(fibers_held=0, run=kept).to_csv(tables / "series.csv.gz", index=False)
    cause = "SimulationUnstable: simulation unstable at step 843210: 7 bond(s) broke"
    pd.DataFrame([{"run": kept, "source": "rerun", "failed": "", "rerun_wall_s": 12.0},
                  {"run": broke, "source": "", "failed": cause, "rerun_wall_s": ""}]).to_csv(
        tables / "runs.csv", index=False)
    default = next(name for name in label_rule.RULES if apply_labels.rule_criteria(name) == OutcomeCriteria())
    before = json.loads((data / "campaign" / "runs" / broke / "result.json").read_text())
    monkeypatch.setattr(sys, "argv", ["apply_labels.py", "--rule", default, "--data", str(data), "--relabel",
                                      str(tables), "--label-study", str(tmp_path / "none"), "--out",
                                      str(tmp_path / "out")])
    apply_labels.main()
    record = json.loads((data / "campaign" / "runs" / broke / "result.json").read_text())
    assert record["outcome"] == "failed" and record["metadata"]["relabelled"]["failed"] == cause
    assert record["metadata"]["relabelled"]["stored"]["outcome"] == before["outcome"] == "none"
    assert cause in (tmp_path / "out" / "README.md").read_text()
    to_read, _ = relabel.runs_to_read([data / "campaign"])
    assert to_read.set_index("run").outcome[broke] == "none"  # the stored outcome, for the relabel
    table = build_dataset([data / "campaign"]).set_index("run")
    assert table.outcome[broke] == "failed" and table.reason[broke] == cause
    assert table.rule_differences[broke] == table.rule_differences[kept] == ""
    assert broke not in set(training_rows(table.reset_index()).run) and kept in set(training_rows(
        table.reset_index()).run)


def test_relabel_tables_keep_a_failed_rerun_whose_folder_is_gone(tmp_path):
    """Resuming from the committed tables with a fresh reruns folder: a failed rerun's row (and cause) stays,
    so it is still read (and the read prefix does not wait for it)."""
    relabel = _load("relabel")
    data, picked = _shipped_copy(tmp_path, ["none"])
    run = next(iter(picked))
    to_read, scenes = relabel.runs_to_read([data / "campaign"])
    out, root = tmp_path / "tables", tmp_path / "reruns"
    (root / run).mkdir(parents=True)
    (root / run / "failed.json").write_text(json.dumps({"reason": "SimulationUnstable: bonds broke"}))
    relabel.write_tables(to_read, scenes, root, out, "python studies/relabel.py")
    shutil.rmtree(root)
    root.mkdir()
    relabel.write_tables(to_read, scenes, root, out, "python studies/relabel.py")
    table = pd.read_csv(out / "runs.csv", keep_default_na=False)
    assert table.set_index("run").failed[run] == "SimulationUnstable: bonds broke"
    assert json.loads((out / "study.json").read_text())["read_prefix"] == 1


def test_export_rebuilds_a_geometry_study_and_keeps_a_run_folders_own_result(tmp_path):
    """studies/export_runs.py on a geometry study: each row's scene rebuilt as studies/geometry.py builds it
    and matched to its folder name; a run folder still on disk gives its result.json verbatim, a row without
    one a result rebuilt from the row; a row whose scene does not match its folder stops the export."""
    import subprocess

    from fiberdesign import Scene
    from fiberdesign.batch import scene_key

    base = Scene().replace(fiber__stiffness_calibration=59.5)
    study = tmp_path / "geometry"
    study.mkdir()
    (study / "study.json").write_text(json.dumps({"command": "python studies/geometry.py", "base": base.to_dict(),
                                                  "diameters_in": [0.3, 0.4], "fiberdesign_version": "test"}))
    rows = []
    for seed, diameter, loading in ((1, 0.3, 15.0), (2, 0.4, 30.0)):
        scene = base.replace(seed=seed, geometry__restriction_diameter=diameter * 0.0254,
                             operation__fiber_loading=loading)
        folder = tmp_path / "runs" / scene_key(scene)
        rows.append({"restriction_diameter_in": diameter, "loading": loading, "folder": str(folder), "seed": seed,
                     "outcome": "permanent", "time_to_bridge_s": 0.2, "fibers_in_plug": 30, "wall_time_s": 9.0,
                     "simulated_time_s": 0.5, "fibers_injected": 300, "reason": ""})
    ran = Path(rows[0]["folder"])
    ran.mkdir(parents=True)
    (ran / "result.json").write_text('{"outcome": "permanent", "metadata": {"criteria": {"kept": true}}}')
    pd.DataFrame(rows).to_csv(study / "runs.csv", index=False)
    out = tmp_path / "exported"
    command = [sys.executable, str(STUDIES / "export_runs.py"), str(study), "--out", str(out)]
    subprocess.run(command, check=True, capture_output=True)
    first, second = (out / "geometry" / "runs" / Path(r["folder"]).name for r in rows)
    assert (first / "result.json").read_text() == (ran / "result.json").read_text()
    rebuilt = json.loads((second / "result.json").read_text())
    assert rebuilt["outcome"] == "permanent" and rebuilt["fibers_in_plug"] == 30
    assert Scene.from_toml(second / "scene.toml").geometry.restriction_diameter == pytest.approx(0.4 * 0.0254)
    pd.DataFrame([{**rows[1], "loading": 20.0}]).to_csv(study / "runs.csv", index=False)  # not the scene it ran
    failed = subprocess.run(command, capture_output=True, text=True)
    assert failed.returncode != 0 and "nothing of it is exported" in failed.stderr


def test_campaign_summary_counts_the_runs_their_cost_and_the_share_bridged_by_bins(tmp_path, save_synthetic_run):
    """studies/campaign_summary.py on a synthetic campaign whose fibers bridge when longer than 12 mm: every
    run joined with its plan scene's estimate (fiberdesign.cost.run_cost, to round-off), core-hours the sum of
    the wall times (1 s a run), and the share bridged 0 in the shortest third of fiber lengths and 1 in the
    longest, each with its exact binomial interval (reference: scipy.stats.binomtest, to 1e-12)."""
    from scipy.stats import binomtest

    from fiberdesign import Scene
    from fiberdesign.batch import scene_key
    from fiberdesign.cost import run_cost
    from fiberdesign.surrogate.plan import SamplingPlan

    summary_module = _load("campaign_summary")
    Scene().replace(fiber__stiffness_calibration=59.5).to_toml(tmp_path / "base.toml")
    plan = SamplingPlan.from_dict({"plan": {"base": "base.toml", "points": 12, "sampler_seed": 3}, "variables": {
        "loading": {"low": "7.5 g/L", "high": "30 g/L"}, "stiffness": {"low": "2 MPa", "high": "6 MPa"},
        "rate": {"low": "0.5 kg/s", "high": "2 kg/s"}, "viscosity": {"low": "12 cP", "high": "200 cP"},
        "fiber_length": {"low": "6 mm", "high": "20 mm"}}}, root=tmp_path)
    scenes = [scene for _, _, scene in plan.scenes()]
    for scene in scenes:
        save_synthetic_run(tmp_path / "c" / "runs" / scene_key(scene), scene,
                           "permanent" if scene.fiber.length > 0.012 else "none")
    table, failed, planned = summary_module.run_rows(tmp_path / "c", plan)
    assert planned == len(table) == 12 and not failed
    for scene in scenes:
        row = table.set_index("run").loc[scene_key(scene)]
        assert (row.estimate_passing_s, row.estimate_held_s) == pytest.approx(run_cost(scene), rel=1e-12)
    result = summary_module.summary(table, failed, planned, ["fiber_length"], 3)
    assert result["core_hours_measured"] == pytest.approx(12 / 3600)
    assert result["outcomes"]["permanent"] + result["outcomes"]["none"] == 12
    bins = result["bridged_by_bins"]
    assert [b["runs"] for b in bins] == [4, 4, 4] and bins[0]["share"] == 0 and bins[-1]["share"] == 1
    for b in bins:
        exact = binomtest(b["bridged"], b["runs"]).proportion_ci(0.95, method="exact")
        assert (b["share_low"], b["share_high"]) == pytest.approx((exact.low, exact.high), abs=1e-12)
    unstable = scenes[0].replace(seed=scenes[0].seed + 1000)  # a run that failed: counted once, not as an outcome
    folder = tmp_path / "c" / "runs" / scene_key(unstable)
    folder.mkdir()
    unstable.to_toml(folder / "scene.toml")
    (folder / "failed.json").write_text(json.dumps({"reason": "SimulationUnstable: bonds broke"}))
    table, failed, planned = summary_module.run_rows(tmp_path / "c", plan)
    assert failed == [f"{folder.name}: SimulationUnstable: bonds broke"] and len(table) == planned == 12
    assert "failed" not in summary_module.summary(table, failed, planned, [], 3)["outcomes"]


def test_a_fiber_length_ladder_keeps_the_base_chains_sphere_spacing_and_is_read_per_ladder(tmp_path):
    """studies/geometry.py --lengths: a fiber of another length than the base's keeps the base chain's sphere
    spacing (as the geometry campaign's fibers do: a 6 mm fiber of 1.6 mm spheres 4 spheres, a 20 mm one 13),
    the base's own length leaves the scene as it was (the diameter study's scenes keep their names); its
    cells and least loadings come one per (diameter, length) ladder, and studies/export_runs.py rebuilds a
    length ladder's scenes as the study built them."""
    import subprocess

    from fiberdesign import Scene
    from fiberdesign.batch import scene_key

    geometry = _load("geometry")
    base = Scene().replace(fiber__length=0.015, fiber__diameter=0.0016, fiber__spheres=10)
    assert geometry.geometry_changes(base, 0.25, 15.0) == {"geometry__restriction_diameter": pytest.approx(0.00635)}
    for length, spheres in ((6.0, 4), (20.0, 13)):
        scene = base.replace(**geometry.geometry_changes(base, 0.25, length))
        assert scene.fiber.length == pytest.approx(length * 1e-3) and scene.fiber.spheres == spheres
        assert scene.fiber.sphere_spacing == pytest.approx(base.fiber.bond_length)
    runs = pd.DataFrame({"restriction_diameter_in": 0.25, "fiber_length_mm": [6.0] * 4 + [20.0] * 4,
                         "loading": [7.5, 7.5, 30.0, 30.0] * 2,
                         "bridged": [False, False, False, True, False, True, True, True]})
    cells, least = geometry.ladder_tables(runs)
    assert len(cells) == 4 and geometry.moved(cells) == "fiber_length_mm"
    assert cells.set_index(["fiber_length_mm", "loading"]).fraction.to_dict() == {
        (6.0, 7.5): 0.0, (6.0, 30.0): 0.5, (20.0, 7.5): 0.5, (20.0, 30.0): 1.0}
    assert least.set_index("fiber_length_mm").least_loading.to_dict() == {6.0: 30.0, 20.0: 7.5}
    assert least.set_index("fiber_length_mm").fiber_length_over_diameter[20.0] == pytest.approx(20 / 6.35)
    study = tmp_path / "geometry_length"
    study.mkdir()
    (study / "study.json").write_text(json.dumps({"command": "python studies/geometry.py", "base": base.to_dict(),
                                                  "diameters_in": [0.25], "lengths_mm": [6.0],
                                                  "fiberdesign_version": "test"}))
    scene = base.replace(seed=3, operation__fiber_loading=15.0, **geometry.geometry_changes(base, 0.25, 6.0))
    row = {"restriction_diameter_in": 0.25, "fiber_length_mm": 6.0, "loading": 15.0, "seed": 3,
           "folder": str(tmp_path / "runs" / scene_key(scene)), "outcome": "none", "time_to_bridge_s": "",
           "fibers_in_plug": 0, "wall_time_s": 5.0, "simulated_time_s": 1.0, "fibers_injected": 900, "reason": ""}
    pd.DataFrame([row]).to_csv(study / "runs.csv", index=False)
    subprocess.run([sys.executable, str(STUDIES / "export_runs.py"), str(study), "--out", str(tmp_path / "out")],
                   check=True, capture_output=True)
    exported = Scene.from_toml(tmp_path / "out" / "geometry_length" / "runs" / scene_key(scene) / "scene.toml")
    assert exported.fiber.spheres == 4 and exported.fiber.length == pytest.approx(0.006)


def test_geometry_slopes_recovers_the_slopes_of_a_known_complementary_log_log_law():
    """studies/geometry_slopes.py's free fit: 4000 Bernoulli draws from P = 1 - exp(-exp(b + w ln x)) give
    back b and w (reference: the law drawn from; tolerance 0.15, about 3 standard errors at this size), and a
    study cell's predictive interval under refits all equal to the law is its binomial central interval."""
    from scipy.stats import binom

    slopes = _load("geometry_slopes")
    rng = np.random.default_rng(5)
    X = np.log(rng.uniform(0.5, 2.0, size=(4000, 2)))
    truth = np.array([-0.5, 1.5, -2.0])
    y = rng.uniform(size=4000) < slopes.cloglog_p(truth, X)
    assert slopes.cloglog_fit(X, y) == pytest.approx(truth, abs=0.15)
    cell = pd.DataFrame({"design_point": ["a"] * 8, "bridged": [True] * 3 + [False] * 5,
                         **{v: [1.0] * 8 for v in slopes.VARIABLES}})
    theta = np.array([-0.4, *np.zeros(len(slopes.VARIABLES))])
    row = slopes.study_cells(cell, theta, np.array([theta] * 20)).iloc[0]
    p = slopes.cloglog_p(theta, np.zeros((1, len(slopes.VARIABLES))))[0]
    assert (row.predictive_k_low, row.predictive_k_high) == (int(binom.ppf(0.025, 8, p)), int(binom.ppf(0.975, 8, p)))
    assert row.inside_predictive and row.k == 3


def test_geometry_slopes_finds_a_diameter_interaction_that_is_there_and_none_that_is_not():
    """studies/geometry_slopes.py's interaction check: runs drawn from a law whose diameter slope grows with the
    fiber length (reference: the law's product weight 1.5 per ln D_t ln L; tolerance 0.5, about 3 standard
    errors at 3000 runs) give that weight with p < 1e-6, and the products with variables the law leaves out
    get p > 0.001; the diameter's slope at the point is the law's there."""
    slopes = _load("geometry_slopes")
    rng = np.random.default_rng(8)
    n = 3000
    table = pd.DataFrame({v: np.exp(rng.uniform(-0.7, 0.7, n)) for v in slopes.VARIABLES})
    logs = np.log(table)
    eta = -0.3 + logs.loading - 1.0 * logs.restriction_diameter + 1.5 * logs.restriction_diameter * logs.fiber_length
    table["bridged"] = rng.uniform(size=n) < slopes.cloglog_p(np.array([0.0, 1.0]), eta.to_numpy()[:, None])
    at = {v: 1.0 for v in slopes.VARIABLES} | {"fiber_length": float(np.exp(0.4))}
    found = slopes.diameter_interactions(table, at).set_index("interaction")
    length = found.loc["ln D_t x ln fiber_length"]
    assert length.weight == pytest.approx(1.5, abs=0.5) and length.p_value < 1e-6
    assert (found.drop("ln D_t x ln fiber_length").p_value > 1e-3).all(), found.to_string()
    assert length.diameter_slope_at_study == pytest.approx(-1.0 + 1.5 * 0.4, abs=0.35)
