"""Does the early "permanent" decision predict a plug that still blocks at the end of injection?

Usage::

    python studies/label_rule.py --campaign data/campaign --out studies/results/label_rule \\
        --runs RUNS [--count 60] [--budget 250] [--workers 2]

A campaign run stops once :class:`fiberdesign.outcome.OutcomeTracker` has
decided it (permanent after a plug held ``confirm_time`` while fibers are
injected). This study picks ``--count`` of the campaign's early-stopped
permanent runs, spread over the design box (greedy maximin in the unit cube of
the plan's scales, among the runs whose estimated cost to the end of
injection, :func:`accumulating_cost`, is at most ``--budget`` CPU seconds;
rerun cheapest first), reruns each scene with today's code **without**
stopping until its injection ends, and compares on each rerun's own series:

* the **early label**: the tracker's outcome at the time it decided (the
  label a campaign run gets), or at the end when it never decided early;
* the **end label**: *blocking* when at the end of injection a plug is
  there (at least ``plug_fibers`` fibers held, for at least ``hold_time``)
  and no fiber has passed since it formed or over the last window,
  whichever is shorter (:func:`fiberdesign.outcome.end_window`:
  ``END_QUIET_TIME``, or longer when fewer than ``WINDOW_FIBERS`` fibers are
  injected in it: a quiet outlet means nothing when no fiber could reach it;
  one window for every rule); the
  definition is :attr:`fiberdesign.outcome.OutcomeTracker.blocking_at_end`.

Candidate rules (longer confirm times; ``quiet_outlet``: a plug confirmed
only when no fiber passed while it held; ``quiet_end``: a run undecided at
the end of injection read by the definition;
:class:`fiberdesign.outcome.OutcomeCriteria`) are replayed on the same series
by the outcome tracker itself, so they are compared on the same runs. Writes
``runs.csv`` (one row per rerun, both labels), ``rules.csv`` (agreement per
rule), ``disagreements.csv`` (each rerun a rule labels otherwise than its
end, per rule), ``series.csv.gz`` (the columns the rules read, every rerun),
``study.json`` and ``rules.png``, after every finished rerun. Resumable:
finished reruns are kept in RUNS, and a rerun the tables in ``--out`` already
hold is not run again (the rerun folders may be lost with the machine; the
committed tables are the study's checkpoint).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from fiberdesign.outcome import END_QUIET_TIME, FIRST_RULE, WINDOW_FIBERS, OutcomeCriteria, end_window

CAMPAIGN_RULE = FIRST_RULE  # the shipped labels' rule

SERIES_COLUMNS = ("time", "fibers_injected", "fibers_passed", "fibers_present", "fibers_held", "injection_backlog")


def injection_backlog(series, scene):
    """The fibers due that found no room at each observation's injection (``injection_backlog`` of the run's
    series): recorded by every run, and rebuilt for a committed table written before it kept that column from
    what it kept, due (rate x time of the injection, one observation interval earlier) less injected (the
    same numbers on every rerun that kept both; tests)."""
    import numpy as np

    if "injection_backlog" in series and series.injection_backlog.notna().all():
        return series.injection_backlog.to_numpy()
    time = series.time.to_numpy()
    interval = float(np.median(np.diff(time))) if len(time) > 1 else float(time[0])
    injected_at = np.minimum(np.clip(time - interval, 0.0, None), scene.operation.injection_time)
    due = np.floor(scene.fiber_injection_rate * injected_at + 1e-9)
    return np.clip(due - series.fibers_injected.to_numpy(), 0, None)


def series_columns(series, scene):
    """The columns of a series that the rules read (:data:`SERIES_COLUMNS`), the backlog rebuilt where a
    committed table lacks it (:func:`injection_backlog`)."""
    return series.assign(injection_backlog=injection_backlog(series, scene))[list(SERIES_COLUMNS)]


def reaches_end(series, scene) -> bool:
    """Whether a series was observed to the end of injection (a rerun stopped by an early decision was not)."""
    return bool(len(series)) and float(series.time.iloc[-1]) >= scene.operation.injection_time - 1e-9


def _feed(series, scene, criteria, until_decided: bool = True):
    """An OutcomeTracker fed the series up to the end of injection (until it decides, if ``until_decided``),
    and the time it decided."""
    from fiberdesign.outcome import OutcomeTracker

    tracker = OutcomeTracker(criteria, end_window(scene))
    end = scene.operation.injection_time
    within = (series.time <= end + 1e-9).to_numpy()
    until = series[within]
    for row, backlog in zip(until.itertuples(), injection_backlog(series, scene)[within]):
        tracker.update(row.time, row.fibers_held, injecting=row.time < end, present=row.fibers_present,
                       passed=row.fibers_passed, backlog=int(backlog))
        if until_decided and tracker.decided:
            return tracker, float(row.time)
    if len(until):
        tracker.end_injection(float(until.time.iloc[-1]))  # the observations stopped just before the end
    return tracker, None


def blocking_at_end(series, scene, criteria) -> bool | None:
    """True when the plug still blocks at the end of injection
    (:attr:`fiberdesign.outcome.OutcomeTracker.blocking_at_end`, the definition); None for a series that
    stopped before it (:func:`reaches_end`)."""
    if not reaches_end(series, scene):
        return None
    tracker, _ = _feed(series, scene, criteria, until_decided=False)
    return bool(tracker.blocking_at_end)


def read_outcome(series, scene, criteria) -> dict:
    """What a run folder records of a series read by ``criteria`` to the end of injection: outcome, time to
    bridge (s, None if it never bridged), fibers in the plug, the time decided (s, None: at the end) and the
    fibers injected before the (permanent) plug formed, as the studies count them (all fibers injected when
    there is none)."""
    tracker, decided_at = _feed(series, scene, criteria)
    if decided_at is None and not reaches_end(series, scene):
        raise ValueError(f"the series stops at {float(series.time.iloc[-1]):.3g} s, before the rule decides and "
                         "before the end of injection")
    seen = series[series.time <= (decided_at if decided_at is not None else scene.operation.injection_time) + 1e-9]
    total = int(seen.fibers_injected.iloc[-1])

    def injected_before(time):
        return int(seen.fibers_injected[seen.time <= time + 1e-9].iloc[-1]) if time is not None else total

    outcome = tracker.outcome
    return {"outcome": outcome, "time_to_bridge_s": tracker.bridged_at, "fibers_in_plug": tracker.fibers_in_plug,
            "decided_at_s": decided_at, "fibers_before_bridging": injected_before(tracker.bridged_at),
            "fibers_before_permanent": injected_before(tracker.bridged_at if outcome == "permanent" else None)}


def replay(series, scene, criteria) -> tuple[str | None, float | None]:
    """(label, time decided) of the outcome rule ``criteria`` (its quiet, end and full-pipe readings included,
    :class:`fiberdesign.outcome.OutcomeCriteria`) replayed on a series to the end of injection; (None, None)
    when the series stopped (at another rule's decision) before this rule decided and before the end."""
    tracker, decided_at = _feed(series, scene, criteria)
    if decided_at is None and not reaches_end(series, scene):
        return None, None
    return tracker.outcome, decided_at


RULES = {  # name -> (confirm time s, quiet outlet, quiet end, full pipe)
    "campaign rule (0.1 s)": (0.1, False, False, False),
    "0.2 s": (0.2, False, False, False),
    "0.3 s": (0.3, False, False, False),
    "0.5 s": (0.5, False, False, False),
    "0.1 s, quiet outlet": (0.1, True, False, False),
    "0.2 s, quiet outlet": (0.2, True, False, False),
    "0.3 s, quiet outlet": (0.3, True, False, False),
    # added after 38 reruns (SEEN_AT_DESIGN): their disagreements were all plugs held at the end of injection
    # that a fiber had passed, so the end of a run undecided until then is read by the definition itself
    "0.1 s, quiet outlet and end": (0.1, True, True, False),
    "0.2 s, quiet outlet and end": (0.2, True, True, False),
    "0.3 s, quiet outlet and end": (0.3, True, True, False),
    # added after all 50 reruns of this study and 41 of the relabel: a plug that fills the simulated pipe to
    # its entrance leaves the scene's loading behind (fibers wait), and running such a rerun to the end of
    # injection cost up to 40x the stored run; the relabel checks it blind on a quarter of its reruns
    "0.3 s, quiet outlet and end, or a full pipe": (0.3, True, True, True),
}
CHOSEN_RULE = "0.3 s, quiet outlet and end, or a full pipe"  # the rule the relabel applies (issue 21)
STRICT_RULE = "0.3 s, quiet outlet and end"  # the chosen rule without its full-pipe reading
SEEN_AT_DESIGN = "seen_at_rule_design.csv"  # the reruns finished when the "and end" rules were added
WRITTEN_AFTER_STUDY = (CHOSEN_RULE,)  # every rerun here was seen before it
TARGET = 0.95  # the share of reruns a rule must label as their end does (issue 21)
MINIMUM_RUNS = 50  # reruns the measurement needs (issue 21)


def replay_rules(series, scene, base) -> dict:
    """{rule name: (label, time decided)} of every rule in RULES replayed on a series (``base``: the
    OutcomeCriteria they vary)."""
    return {name: replay(series, scene, rule_criteria(name, base)) for name in RULES}


def rule_criteria(name: str, base=CAMPAIGN_RULE):
    """The OutcomeCriteria of a rule of :data:`RULES` (``base``'s other fields)."""
    confirm, quiet_outlet, quiet_end, full_pipe = RULES[name]
    return replace(base, confirm_time=confirm, quiet_outlet=quiet_outlet, quiet_end=quiet_end, full_pipe=full_pipe)


def save_runs(out: Path, table, series_all: list) -> None:
    """``runs.csv`` (one row per rerun) and ``series.csv.gz`` (the columns the rules read, every rerun)."""
    import pandas as pd

    from fiberdesign.outputs import write_atomic

    out.mkdir(parents=True, exist_ok=True)
    # through a temporary file renamed over the table: they are the study's checkpoint, and a write cut short
    # (an interruption, a commit of the folder meanwhile) must leave the previous one whole
    # (the series first: a copy taken between the two writes then holds the series of every run it lists)
    if series_all:  # gzip bytes: write_atomic writes text
        pd.concat(series_all).to_csv(out / "series.csv.gz.tmp", index=False, compression="gzip")
        os.replace(out / "series.csv.gz.tmp", out / "series.csv.gz")
    write_atomic(out / "runs.csv", table.to_csv(index=False))


def choose(dataset, scales: dict, count: int, budget: float):
    """Early-stopped permanent runs spread over the box (greedy maximin), each estimated within ``budget``."""
    runs = dataset[(dataset.outcome == "permanent") & (dataset.estimated_s <= budget)].reset_index(drop=True)
    cube = np.column_stack([(np.log(runs[v]) - math.log(lo)) / math.log(hi / lo) if scale == "log"
                            else (runs[v] - lo) / (hi - lo) for v, (lo, hi, scale) in scales.items()])
    chosen = [int(np.argmin(np.linalg.norm(cube - 0.5, axis=1)))]
    distance = np.linalg.norm(cube - cube[chosen[0]], axis=1)
    distance[chosen[0]] = -1.0
    while len(chosen) < min(count, len(runs)):  # other seeds of a chosen point come last (distance 0)
        k = int(np.argmax(distance))
        chosen.append(k)
        distance = np.minimum(distance, np.linalg.norm(cube - cube[k], axis=1))
        distance[chosen] = -1.0
    return runs.iloc[chosen].reset_index(drop=True)


def accumulating_cost(scene, timestep: float) -> float:
    """Rough CPU seconds of a rerun to the end of injection when every fiber pumped stays in the pipe
    (a plug that holds): steps x (c0 + c1 x spheres) with the per-step costs of :mod:`fiberdesign.cost`,
    the spheres growing linearly from none (its "held" case, cut at the end of injection). The study's
    choice is the same as with the 21 us of issue 23's fit that it was made with (checked: the 56 runs
    chosen under a 2000 s budget are the same)."""
    from fiberdesign.cost import SPHERE_STEP_SECONDS, STEP_SECONDS

    steps = scene.operation.injection_time / timestep
    spheres = scene.fiber.spheres * scene.fiber_injection_rate * scene.operation.injection_time / 2
    return steps * (STEP_SECONDS + SPHERE_STEP_SECONDS * spheres)


def rerun(folder: str, scene_dict: dict, criteria: dict | None = None) -> str:
    """Run a scene to the end of its injection, without stopping early or (``criteria``: the fields of an
    OutcomeCriteria) until that rule decides; a failure is recorded."""
    import warnings

    warnings.simplefilter("ignore")
    from fiberdesign.outputs import mark_folder, write_atomic
    from fiberdesign.run import simulate
    from fiberdesign.scene import Scene

    scene = Scene.from_dict(scene_dict)
    path = Path(folder)
    try:
        simulate(scene, path, criteria=OutcomeCriteria(**criteria) if criteria else CAMPAIGN_RULE,
                 early_stop=criteria is not None,
                 max_time=scene.operation.injection_time, plot=False, overwrite=True)
        return "done"
    except Exception as err:  # recorded, never dropped
        path.mkdir(parents=True, exist_ok=True)
        mark_folder(path, "run")
        write_atomic(path / "failed.json", json.dumps({"reason": f"{type(err).__name__}: {err}"}))
        return f"failed: {type(err).__name__}"


def main() -> None:
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from tqdm import tqdm

    from fiberdesign.provenance import script_command
    from fiberdesign.scene import Scene
    from fiberdesign.surrogate.dataset import build_dataset
    from fiberdesign.surrogate.plan import SamplingPlan

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--campaign", default="data/campaign", help="campaign folder (runs/ and plan.toml)")
    parser.add_argument("--out", default="studies/results/label_rule")
    parser.add_argument("--runs", required=True, help="folder for the reruns (kept; a rerun resumes)")
    parser.add_argument("--count", type=int, default=60)
    parser.add_argument("--budget", type=float, default=2000.0, help="largest estimated rerun cost, CPU s "
                        "(accumulating_cost)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--dry-run", action="store_true", help="print the choice and its estimated cost only")
    parser.add_argument("--shard", default="0/1", help="K/N: rerun every N-th job from the K-th (processes that "
                        "share RUNS split the work; the tables are written from whatever has finished)")
    parser.add_argument("--tables-only", action="store_true", help="write the tables from the finished reruns")
    args = parser.parse_args()

    campaign, out, root = Path(args.campaign), Path(args.out), Path(args.runs)
    plan = SamplingPlan.from_toml(campaign / "plan.toml")
    dataset = build_dataset([campaign / "runs"])
    scenes = {row.run: Scene.from_toml(Path(row.folder) / "scene.toml") for row in dataset.itertuples()}
    dataset["injection_time_s"] = [scenes[r].operation.injection_time for r in dataset.run]
    dataset["estimated_s"] = [accumulating_cost(scenes[r], t) for r, t in zip(dataset.run, dataset.timestep_s)]
    scales = {r.name: (r.low, r.high, r.scale) for r in plan.ranges}
    picked = choose(dataset, scales, args.count, args.budget)
    print(f"{len(picked)} early-stopped permanent runs chosen; estimated {picked.estimated_s.sum() / 3600:.2f} "
          f"CPU-hours ({picked.estimated_s.sum() / 3600 / max(1, args.workers):.2f} h on {args.workers} workers)",
          file=sys.stderr)
    if args.dry_run:
        return
    shard, shards = (int(k) for k in args.shard.split("/"))
    order = picked.sort_values("estimated_s").run.tolist()  # cheapest first: the most reruns finish soonest
    restored = restore(out)  # a rerun whose series the committed tables hold is not run again
    jobs = {str(root / run): scenes[run].to_dict() for i, run in enumerate(order) if i % shards == shard
            and run not in restored
            and not ((root / run / "result.json").exists() or (root / run / "failed.json").exists())}
    tables = dict(picked=picked, scenes=scenes, root=root, restored=restored, out=out, scales=scales,
                  command=script_command(leave_out=["--tables-only"]))
    if jobs and not args.tables_only:
        with ProcessPoolExecutor(max_workers=max(1, args.workers)) as pool:
            futures = {pool.submit(rerun, folder, scene): folder for folder, scene in jobs.items()}
            bar = tqdm(total=len(picked), initial=len(picked) - len(jobs), desc="reruns", unit="run", file=sys.stderr)
            for future in as_completed(futures):
                bar.set_postfix_str(f"{Path(futures[future]).name}: {future.result()}")
                bar.update()
                write_tables(**tables)  # after every rerun: an interrupted study keeps what finished
            bar.close()
    print(write_tables(**tables).to_string(index=False))


def restore(out: Path) -> dict:
    """{run: (row, series)} of the reruns a previous write of ``out`` recorded (``runs.csv`` and
    ``series.csv.gz``), so the study resumes from its committed tables when the rerun folders are gone."""
    import pandas as pd

    if not (out / "runs.csv").exists():
        return {}
    rows = pd.read_csv(out / "runs.csv", keep_default_na=False)
    series = (pd.read_csv(out / "series.csv.gz") if (out / "series.csv.gz").exists()
              else pd.DataFrame(columns=[*SERIES_COLUMNS, "run"]))
    restored = {}
    for row in rows.to_dict("records"):
        own = series[series.run == row["run"]].drop(columns="run").reset_index(drop=True)
        if row.get("failed") or not own.empty:
            restored[row["run"]] = (row, own)
    return restored


def write_tables(picked, scenes, root: Path, restored: dict, out: Path, scales: dict, command: str):
    """Write runs.csv, series.csv.gz, rules.csv, study.json and rules.png from every finished rerun (its
    folder in ``root``, else the ``restored`` tables); returns the rules summary."""
    import pandas as pd

    from fiberdesign import __version__
    from fiberdesign.run import RunResult

    base = CAMPAIGN_RULE
    rows, series_all, rules = [], [], {name: [] for name in RULES}
    for stored in picked.itertuples():
        folder = root / stored.run
        row = {"run": stored.run, "stored_outcome": stored.outcome, "stored_stop_s": stored.simulated_time_s,
               **{v: getattr(stored, v) for v in scales}, "injection_time_s": stored.injection_time_s}
        failed = (json.loads((folder / "failed.json").read_text())["reason"] if (folder / "failed.json").exists()
                  else restored.get(stored.run, ({}, None))[0].get("failed"))
        if failed:
            rows.append({**row, "failed": failed})
            continue
        if (folder / "result.json").exists():
            result = RunResult.load(folder)
            series, scene, wall = result.series, result.scene, result.metadata["wall_time_s"]
        elif stored.run in restored:
            series, scene, wall = restored[stored.run][1], scenes[stored.run], restored[stored.run][0]["rerun_wall_s"]
        else:  # not rerun yet
            continue
        series_all.append(series_columns(series, scene).assign(run=stored.run))
        early, decided_at = replay(series, scene, base)
        blocking = blocking_at_end(series, scene, base)
        row.update({"early_label": early, "decided_at_s": decided_at, "end_blocking": blocking,
                    "end_window_s": end_window(scene),
                    "held_at_end": int(series.fibers_held.iloc[-1]),
                    "passed_after_decision": (int(series.fibers_passed.iloc[-1]
                                                  - series.fibers_passed[series.time <= decided_at + 1e-9].iloc[-1])
                                              if decided_at is not None else None),
                    "rerun_wall_s": float(wall), "failed": ""})
        for name, (label, at) in replay_rules(series, scene, base).items():
            rules[name].append({"run": stored.run, "label": label, "decided_at_s": at, "end_blocking": blocking,
                                "saved_share": (1 - at / scene.operation.injection_time) if at is not None else 0.0})
        rows.append(row)
    table = pd.DataFrame(rows)
    save_runs(out, table, series_all)
    seen = set(pd.read_csv(out / SEEN_AT_DESIGN).run) if (out / SEEN_AT_DESIGN).exists() else set()
    summary = []
    for name, entries in rules.items():
        frame = pd.DataFrame(entries)
        if frame.empty:
            continue
        permanent = frame.label == "permanent"
        later = ~frame.run.isin(seen) & (name not in WRITTEN_AFTER_STUDY)  # finished after the rule was written
        summary.append({"rule": name, "runs": len(frame),
                        "agree": int((permanent == frame.end_blocking).sum()),
                        "agreement": float((permanent == frame.end_blocking).mean()),
                        "later_runs": int(later.sum()),
                        "later_agree": int(((permanent == frame.end_blocking) & later).sum()),
                        "permanent_not_blocking": int((permanent & ~frame.end_blocking).sum()),
                        "blocking_not_permanent": int((~permanent & frame.end_blocking).sum()),
                        "mean_saved_share": float(frame.saved_share.mean())})
    summary = pd.DataFrame(summary)
    summary.to_csv(out / "rules.csv", index=False)
    # every rerun a rule labels otherwise than its end of injection, with what the end showed
    wrong = [{"rule": name, **entry} for name, entries in rules.items() for entry in entries
             if (entry["label"] == "permanent") != entry["end_blocking"]]
    shown = table[[c for c in ("run", "held_at_end", "passed_after_decision", "injection_time_s", *scales)
                   if c in table]] if len(table) else table
    disagreements = pd.DataFrame(wrong, columns=["rule", "run", "label", "decided_at_s", "end_blocking",
                                                 "saved_share"]).drop(columns="saved_share")
    disagreements = disagreements.merge(shown, on="run", how="left")
    disagreements.to_csv(out / "disagreements.csv", index=False)
    (out / "study.json").write_text(json.dumps({
        "command": command, "fiberdesign_version": __version__,
        "criteria": base.as_dict(), "end_window": {"quiet_time_s": END_QUIET_TIME, "window_fibers": WINDOW_FIBERS},
        "rules": RULES,
        "runs": len(table), "failed": int((table.get("failed", pd.Series(dtype=str)).fillna("") != "").sum())},
        indent=2))
    if not summary.empty:
        _plot(summary, out / "rules.png")
        write_readme(out, summary, table, disagreements, len(picked))
    return summary


def write_readme(out: Path, summary, table, disagreements, count: int) -> None:
    """README.md of the study from its tables: the agreement of each rule, the campaign rule's disagreements."""
    lines = ["| rule | agree | permanent but not blocking | blocking but not permanent | later reruns agree | "
             "injection saved |", "| --- | --- | --- | --- | --- | --- |"]
    for r in summary.itertuples():
        later = f"{r.later_agree}/{r.later_runs}" if r.later_runs else "-"
        lines.append(f"| {r.rule} | {r.agree}/{r.runs} ({100 * r.agreement:.0f} %) | {r.permanent_not_blocking} | "
                     f"{r.blocking_not_permanent} | {later} | {100 * r.mean_saved_share:.0f} % |")
    campaign = disagreements[disagreements.rule == "campaign rule (0.1 s)"]
    done, wall = len(table), table.rerun_wall_s
    reach = (done - len(campaign) + (count - done)) / count  # if every rerun still to come agreed
    verdict = (f"**The campaign rule fails the target**: {len(campaign)} of {done} disagree, so even if every rerun "
               f"left agreed it would end at {100 * reach:.1f} % of {count}, below {100 * TARGET:.0f} %."
               if reach < TARGET else f"The campaign rule: {len(campaign)} of {done} disagree.")
    missed = "\n".join(f"* `{r.run}`: decided at {r.decided_at_s:.2f} s of {r.injection_time_s:.2f} s; at the end "
                        f"{r.held_at_end:.0f} fibers held, {r.passed_after_decision:.0f} passed after the decision"
                        for r in campaign.itertuples())
    status = ("complete" if done >= count else f"{done} of {count} reruns" if done >= MINIMUM_RUNS
              else f"interim: {done} of {count} reruns")
    stopped = (f" It was stopped at {done} reruns, past the target's {MINIMUM_RUNS}: the {count - done} left are the "
               "costliest (cheapest first), and `studies/relabel.py` reruns their scenes under the chosen rule."
               if MINIMUM_RUNS <= done < count else "")
    text = f"""# The early "permanent" decision against running to the end of injection (issue 21, item 7): {status}

Made by `python studies/label_rule.py --runs RUNS --count {count} --budget 2000 --workers 2` (this README
and the tables after every rerun; `--tables-only` rewrites them from the finished reruns; `study.json`).
The study picks {count} of the campaign's early-stopped permanent runs spread over the design box (greedy
maximin in the plan's unit cube among the runs whose estimated rerun cost is at most 2000 core-seconds,
rerun cheapest first) and reruns each scene with today's code **without** stopping until its injection
ends. On each rerun's own series it compares the label each rule gives with the definition at the end of
injection: *blocking* when a plug is there (at least 3 fibers held for at least 0.02 s) and no fiber has
passed since it formed or over the end window (0.1 s, or the time 10 fibers take to be injected),
whichever is shorter (`fiberdesign.outcome.OutcomeTracker.blocking_at_end`). The target: at least
{MINIMUM_RUNS} reruns, a rule that agrees on at least {100 * TARGET:.0f} %.{stopped}

Agreement of each rule with the end of injection (`rules.csv`, `rules.png`; every disagreement, per rule,
in `disagreements.csv`; "injection saved": the mean share of the injection a run stopped at the rule's
decision would not simulate):

{chr(10).join(lines)}

{verdict} Its disagreements, each a plug it calls permanent that does not block at the end of injection:

{missed}

A plug still holding fibers at the end that lets one or two through is a leaking plug: no rule that reads
only the held fibers can tell it, since a run still undecided when its injection ends is called permanent
for the fibers it holds.

**Rules added after 38 reruns.** The "quiet outlet and end" rules (confirm a plug only when nothing passed
while it held; a run undecided at the end of injection read by the definition itself) were written after the
first 38 reruns (`{SEEN_AT_DESIGN}`) had shown such disagreements, so on those 38 they agree by design where
the end decides; "later reruns agree" scores every rule on the reruns that finished after, the fair test.
The rules live in `fiberdesign.outcome` (`OutcomeCriteria.quiet_outlet`, `quiet_end`; off by default: the
shipped labels are the campaign rule's) and the study replays them through the tracker itself. A rule change
relabels the training runs: `studies/relabel.py` reruns every shipped scene, whatever its stored outcome (a
rerun with today's code is a fresh draw, not its stored run continued; `studies/results/relabel/`).

**The chosen rule: "0.3 s, quiet outlet and end, or a full pipe".** Written after all 50 reruns here had been
seen (so it has no later reruns in this table), when the relabel's reruns of the Fig. 14 study showed where
their time went: a plug that backs the fibers up to the entrance of the simulated pipe leaves every fiber due
after it waiting (the run no longer injects at the scene's loading), and running such a rerun on to the end
of injection cost up to 40 times the stored run. Its full-pipe reading confirms a bridged plug there; its
check against the end of injection is the relabel's (`full_pipe_check.csv`, which also counts the reruns
here that it decides that way; one relabel rerun in four, by run hash, goes on past a full pipe).

A stored permanent label can also fail to repeat: the stored label belongs to the code that made it, and a
rerun with today's code may never hold a plug (every rule then calls it none or temporary, as its end
does). The reruns took {wall.min():.0f}-{wall.max():.0f} s each on one core (median {wall.median():.0f} s;
some longer because a worker was paused or shared its core).
"""
    (out / "README.md").write_text(text)


def _plot(summary, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 1.2 + 0.35 * len(summary)))
    ax.barh(summary.rule, summary.agreement * 100, color="tab:blue")
    ax.axvline(100 * TARGET, color="k", ls="--", lw=1, label=f"{100 * TARGET:.0f} % target")
    for y, (a, s) in enumerate(zip(summary.agreement, summary.mean_saved_share)):
        ax.text(a * 100 + 0.5, y, f"{a * 100:.0f} %, saves {s * 100:.0f} % of injection", va="center", fontsize=8)
    ax.set_xlim(0, 130)
    ax.set_xlabel("early label = blocking at end of injection (% of reruns)")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
