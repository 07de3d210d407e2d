"""Rerun every training run with today's code under the chosen outcome rule, so that every label is read alike.

Usage::

    python studies/relabel.py --runs RUNS [--workers 2] [--dry-run] [--shard K/N] [--tables-only]

The label study (``studies/label_rule.py``) measures the early "permanent"
decision against the end of injection. When the rule changes, the shipped
labels must be read again under it. A rerun (the same scene and seed, today's
code) does not repeat the stored trajectory: the code changed since the
shipped runs, and a bridging run amplifies any difference (``runs.csv``,
``stored_trajectory``: whether the stored rule gives the rerun the stored
label, a permanent one within two observations of the stored stop). A rerun is therefore a fresh draw, and
rerunning only the stored permanents would bias the labels towards none (a
stored none never gets its fresh chance to bridge): **every** shipped scene is
rerun, whatever its stored outcome. Each goes until the chosen rule decides
(:data:`FULL_PIPE`: a plug held 0.3 s with nothing passing, or one that fills
the pipe to its entrance, else the end of injection read by the definition);
one rerun in :data:`CHECK_EVERY` goes on to the end of injection
(:func:`rerun_rule`), so the chosen rule's early decisions are checked against
the end of injection on reruns read after it was written
(``early_decision_check.csv``; ``full_pipe_check.csv`` for the full-pipe
reading alone). :data:`label_rule.RULES` are all replayed on each
series; a rule not decided where it stopped is unread there. Writes
``runs.csv`` (one row per rerun: the stored outcome and each rule's label and
decision time), ``series.csv.gz`` (the columns the rules read), ``rules.csv``
(per rule: the labels and how many moved) and ``study.json`` into ``--out``
after a rerun, at most every :data:`WRITE_EVERY_S`, and at the end; resumable like the label study (the committed tables are
its checkpoint); a run the label study already reran to the end of its
injection is read from that study's tables instead of being run again.

Reruns go in :func:`rerun_order`: the Fig. 14 study whole first (the
reference slice), then every other run in run-hash order. A run's hash is a
digest of its scene, so that order knows nothing of the outcomes, and the
runs before the first unread one (:func:`read_prefix`) are an outcome-blind
sample of every study and campaign at any point of the relabel: that prefix
is what ``studies/apply_labels.py --read-prefix`` applies while the rest is
still being read (at 262 read, about 30 core-hours were left: in CPU time a
rerun costs 1.0-1.3x its stored run, one that goes on past a full pipe 5.7x).
Nothing in ``data/`` is changed: applying a rule is a later, separate step.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from itertools import takewhile
from pathlib import Path

from label_rule import (CAMPAIGN_RULE, CHOSEN_RULE, RULES, STRICT_RULE, accumulating_cost, blocking_at_end,
                        replay_rules, rerun, restore, rule_criteria, save_runs, series_columns)

LABEL_STUDY = Path("studies/results/label_rule")  # its reruns ran to the end of injection: each serves here too

# read whole before the rest: the paper's reference slice (whose held-out check is the first must-show)
WHOLE_FIRST = ("fig14_zone",)

# every quiet rule of RULES decides on a series stopped by STRICTEST (the plain 0.5 s rule may not: unread there)
STRICTEST = rule_criteria(STRICT_RULE).as_dict()
FULL_PIPE = rule_criteria(CHOSEN_RULE).as_dict()  # also stops where a plug fills the pipe
# The check reruns, by phase: (runs read when the phase began, one rerun in how many by run hash, how far it
# runs on). Every set is a subset of the one before it (hash % 16 within % 8 within % 4), so each is blind to
# the outcome. Until 262 runs were read, a check went on to STRICTEST's decision (which checks the full-pipe
# reading alone); one in 8 from then, when those checks were nearly half of what was left. From 333, a check
# runs to the end of injection, which checks every early decision of the chosen rule (its 0.3 s quiet reading
# too) on reruns made after the rule was written. The rate fell as the CPU time of those checks came in: a
# permanent check run on past a full pipe cost 10.6x its stored run (11 runs; 2.2x when stopped by the rule),
# and at 350 read the checks were about 10 of the 32 core-hours left at one in 8.
CHECK_PHASES = ((0, 4, "strictest"), (262, 8, "strictest"), (333, 4, "end"), (349, 8, "end"), (350, 16, "end"))
CHECK_EVERY = CHECK_PHASES[-1][1]  # today's
# Check reruns cut by their cost, not by anything they showed: each stops at the chosen rule like any other
# rerun, and is no check. The one (campaign, 0.14 kg/s, 7 s of injection, the pipe full from early on) had run
# on 45 min of one core to 2.2 s of its injection at 903 read, its run-on estimated at 11.8 core-hours
# (accumulating_cost) while the other 90 runs left needed about 2.5.
CHECK_CUT = {"ce31c221c000": "cut at 903 read: run-on estimated at 11.8 core-hours (2.2 s of 7 s done)"}


def rerun_rule(run: str) -> dict | None:
    """The criteria a rerun stops by: :data:`FULL_PIPE`, except one in :data:`CHECK_EVERY` (by run hash),
    which runs to the end of its injection (None), so that the chosen rule's early decisions are checked
    against the end on runs it was not written from (:func:`early_decision_check`; earlier phases:
    :data:`CHECK_PHASES`)."""
    return None if int(run, 16) % CHECK_EVERY == 0 and run not in CHECK_CUT else FULL_PIPE


def stored_outcome(folder: Path, outcome: str) -> str:
    """The outcome a run folder was stored with: ``outcome`` unless ``studies/apply_labels.py`` relabelled it
    (then its first stored one, ``metadata.relabelled.stored``)."""
    if not (folder / "result.json").exists():  # failed as stored
        return outcome
    meta = json.loads((folder / "result.json").read_text())["metadata"]
    return meta.get("relabelled", {}).get("stored", {}).get("outcome", outcome)


def runs_to_read(roots):
    """Every shipped run (whatever its stored outcome: a rerun is a fresh draw), one row per scene (studies
    share runs), with their scenes; ``outcome`` is the stored one (:func:`stored_outcome`)."""
    from fiberdesign.scene import Scene
    from fiberdesign.surrogate.dataset import build_dataset

    read = build_dataset(roots)
    read["outcome"] = [stored_outcome(Path(f), o) for f, o in zip(read.folder, read.outcome)]
    scenes = {row.run: Scene.from_toml(Path(row.folder) / "scene.toml") for row in read.itertuples()}
    studies = read.groupby("run").folder.apply(lambda f: ";".join(sorted({Path(x).parents[1].name for x in f})))
    read = read.drop_duplicates("run").set_index("run").assign(studies=studies).reset_index()
    read["estimated_s"] = [accumulating_cost(scenes[r], t) for r, t in zip(read.run, read.timestep_s)]
    return read, {run: scenes[run] for run in read.run}


def write_tables(to_read, scenes, root: Path, out: Path, command: str, borrowed: dict | None = None,
                 read: dict | None = None):
    """runs.csv, series.csv.gz, rules.csv and study.json from every finished rerun (its folder in ``root``, else
    the committed tables in ``out``, else the label study's rerun in ``borrowed``, :func:`label_rule.restore`);
    returns the rules summary. ``read`` ({run: (row, series)}, filled here) keeps each rerun's replayed row
    between calls: replaying every rule on every series after each rerun took a quarter of a core."""
    import numpy as np
    import pandas as pd

    from fiberdesign import __version__
    from fiberdesign.run import RunResult

    read = {} if read is None else read
    old = old_series = None
    if not read:  # the first write: a rerun whose folder is gone is in the committed tables (later: in ``read``)
        if (out / "runs.csv").exists():
            old = pd.read_csv(out / "runs.csv", keep_default_na=False).set_index("run")
        if (out / "series.csv.gz").exists():
            old_series = pd.read_csv(out / "series.csv.gz")
    base = CAMPAIGN_RULE
    rows, series_all = [], []
    for stored in to_read.itertuples():
        if stored.run in read:
            row, series = read[stored.run]
            rows.append(row)
            if series is not None:
                series_all.append(series)
            continue
        folder = root / stored.run
        row = {"run": stored.run, "studies": stored.studies, "stored_outcome": stored.outcome,
               "stored_stop_s": stored.simulated_time_s,
               "injection_time_s": scenes[stored.run].operation.injection_time}
        if (folder / "failed.json").exists():
            failed = json.loads((folder / "failed.json").read_text())["reason"]
        elif not (folder / "result.json").exists() and old is not None and stored.run in old.index:
            failed = old.loc[stored.run, "failed"]  # a failed rerun whose folder is gone (else "")
        else:
            failed = ""
        if failed:
            rows.append({**row, "failed": failed})
            read[stored.run] = (rows[-1], None)
            continue
        kept = (old_series[old_series.run == stored.run].drop(columns="run").reset_index(drop=True)
                if old_series is not None and not (folder / "result.json").exists() else None)
        if (folder / "result.json").exists():
            result = RunResult.load(folder)
            series, wall, source = result.series, result.metadata["wall_time_s"], "rerun"
            row["rerun_cpu_s"] = result.metadata.get("cpu_time_s")  # None: a rerun made before it was recorded
            full_pipe = bool(result.metadata["criteria"].get("full_pipe", False))
            source_code = result.metadata["versions"].get("fiberdesign_source", "not recorded")
        elif kept is not None and not kept.empty:  # a rerun of this study whose folder is gone
            previous = old.loc[stored.run]
            series, wall, source = kept, float(previous["rerun_wall_s"]), "rerun"
            row["rerun_cpu_s"] = previous.get("rerun_cpu_s")
            full_pipe = str(previous.get("stopped_at_full_pipe", "")) == "True"
            source_code = str(previous.get("rerun_source", "not recorded") or "not recorded")
        elif borrowed and stored.run in borrowed and not borrowed[stored.run][0].get("failed"):
            row_b, series = borrowed[stored.run]  # its series stays in the label study's tables
            wall, source, full_pipe = float(row_b["rerun_wall_s"]), "label study", False
            source_code = "not recorded"
        else:
            continue
        row["stopped_at_full_pipe"] = full_pipe  # the rule the rerun stopped by (rerun_rule) had the reading
        row["rerun_source"] = source_code  # the git commit of the code that reran it (run metadata)
        scene = scenes[stored.run]
        series = series_columns(series, scene)
        row.update({"end_blocking": blocking_at_end(series, scene, base), "rerun_stop_s": float(series.time.iloc[-1]),
                    "rerun_wall_s": wall, "source": source, "failed": ""})
        for name, (label, at) in replay_rules(series, scene, base).items():
            row[f"label: {name}"], row[f"decided: {name}"] = label or "", at  # "": stopped before it decided
        row["stored_trajectory"] = repeats_stored(series, row, stored)
        if source == "rerun":
            series_all.append(series.assign(run=stored.run))
        rows.append(row)
        read[stored.run] = (row, series_all[-1] if source == "rerun" else None)
    table = pd.DataFrame(rows)
    save_runs(out, table, series_all)
    done = table[table.get("failed", pd.Series("", index=table.index)) == ""] if len(table) else table
    summary = pd.DataFrame([{"rule": name, "read": int((done[f"label: {name}"] != "").sum()),
                             **{outcome: int((done[f"label: {name}"] == outcome).sum())
                                for outcome in ("permanent", "temporary", "none")},
                             "moved": int(((done[f"label: {name}"] != done.stored_outcome)
                                           & (done[f"label: {name}"] != "")).sum())}
                            for name in RULES if f"label: {name}" in done])
    summary.to_csv(out / "rules.csv", index=False)
    rows_md = "\n".join(f"| {r.rule} | {r.permanent} | {r.temporary} | {r.none} | {r.moved} |"
                        for r in summary.itertuples())
    borrowed_n = int((done.source == "label study").sum()) if len(done) else 0
    stored_wall = to_read.set_index("run").wall_time_s
    own = done[done.source == "rerun"] if len(done) else done
    ratio = own.rerun_wall_s.sum() / stored_wall[own.run].sum() if len(own) else float("nan")
    left = stored_wall.drop(index=list(done.run) if len(done) else [])
    checked = np.asarray([rerun_rule(run) is None for run in left.index], bool)
    if len(own):
        timed = own[pd.to_numeric(own.get("rerun_cpu_s"), errors="coerce").notna()]  # CPU time: no pause or crowd
        by_rule = timed.stopped_at_full_pipe.astype(str) == "True"  # stopped by today's rule, else a check

        def cpu_ratio(rows):
            return pd.to_numeric(rows.rerun_cpu_s).sum() / stored_wall[rows.run].sum() if len(rows) else math.nan

        ratio_now, ratio_check = cpu_ratio(timed[by_rule]), cpu_ratio(timed[~by_rule])
        ahead = (ratio_now * left[~checked].sum() + ratio_check * left[checked].sum()) / 3600
    cost = (f"Its own {len(own)} reruns took {own.rerun_wall_s.sum() / 3600:.1f} core-hours, {ratio:.1f} times "
            f"what the same runs took as stored, in wall time with other work sharing the cores. In CPU time "
            f"(where recorded) the {int(by_rule.sum())} stopped by today's rule took {ratio_now:.1f} times their "
            f"stored runs, the {int((~by_rule).sum())} check reruns run on past it {ratio_check:.1f} times; the "
            f"{len(left)} left ({int(checked.sum())} of them checks) took {left.sum() / 3600:.1f} core-hours as "
            f"stored, so about {ahead:.0f} more at those ratios." if len(own) else "")
    prefix = read_prefix(rerun_order(to_read), table.run if len(table) else [])  # a failed rerun is read too
    whole = [name for name in WHOLE_FIRST if to_read.studies.str.contains(name).any()]
    kinds = {outcome: int((to_read.outcome == outcome).sum()) for outcome in ("permanent", "temporary", "none")}
    repeated = {outcome: (int(group.stored_trajectory.sum()), len(group))
                for outcome, group in done.groupby("stored_outcome")} if len(done) else {}
    repeat_text = ", ".join(f"{k} of {n} stored {outcome}" for outcome, (k, n) in repeated.items())
    seen = set(pd.read_csv(out / SEEN_AT_FULL_PIPE).run) if (out / SEEN_AT_FULL_PIPE).exists() else set()
    check = full_pipe_check(done, seen)
    phases = "; ".join(f"one in {every} from {start} read" for start, every, _ in CHECK_PHASES)
    phases += "".join(f"; {run} no check, {why}" for run, why in CHECK_CUT.items())
    check_text = (f"it agrees on {int(check.agree.sum())} of {len(check)} reruns it decided, "
                  f"{int((check.agree & check.blind).sum())} of {int(check.blind.sum())} read after it was written")
    seen_quiet = set(pd.read_csv(SEEN_AT_QUIET).run) if SEEN_AT_QUIET.exists() else set()
    early = early_decision_check(done, seen, seen_quiet)
    blind = early[early.blind.astype(bool)]
    early_text = (f"{int(early.agree.sum())} of {len(early)} agree, {int(blind.agree.sum())} of {len(blind)} of "
                  f"those read after the reading that decided them was written "
                  f"({int((blind.reading == '0.3 s quiet outlet').sum())} by the 0.3 s quiet reading, "
                  f"{int((blind.reading == 'full pipe').sum())} by a full pipe)")
    wrong = early[~early.agree.astype(bool)]
    wrong_text = ("" if wrong.empty else " Disagreements: " + "; ".join(
        f"`{r.run}` ({r.reading} at {r.decided_at_s:.2f} s of {r.injection_time_s:.2f} s; blocking at the end: "
        f"{r.end_blocking})" for r in wrong.itertuples()) + ".")
    (out / "README.md").write_text(f"""# Relabel: every training run rerun with today's code under the chosen rule (issue 21)

Made by `python studies/relabel.py --runs RUNS --workers 2` (this README and the tables after a rerun, at most every {WRITE_EVERY_S:.0f} s;
`--tables-only` rewrites them; `study.json`). {len(to_read)} runs of the shipped folders (one per scene:
{kinds["permanent"]} permanent, {kinds["temporary"]} temporary, {kinds["none"]} none as stored); {len(done)}
read so far ({borrowed_n} from the label study's reruns to the end of injection, `studies/results/label_rule/`).
A rerun is a fresh draw, not its stored run continued: the stored rule, replayed on the reruns, repeats the
stored label (and a permanent's stop within two observations) on {repeat_text} (`stored_trajectory`), so
every scene is rerun, whatever its stored outcome (rerunning only the permanent ones would leave each stored
none without its fresh chance to bridge, and bias the labels towards none). Each is rerun until a plug has held 0.3 s
with nothing passing, or has filled the pipe to its entrance (a fiber due finds no room), else to the end of
injection. Some reruns go on past that decision, chosen by run hash (blind to the outcome), at a rate set
as their cost came in ({phases}): until 333 runs were read they went on past a full pipe, so that it
is checked against the end of injection (`full_pipe_check.csv`: {check_text}); from 333, to the end of
injection, past any early decision of the chosen rule. Every early decision (a permanent plug by the 0.3 s
quiet reading or by a full pipe) of a rerun observed to the end of injection is compared with the end's
verdict (`early_decision_check.csv`, the label study's reruns included): {early_text}.{wrong_text}
Every candidate of the label study is replayed on the series (a rule that had not decided where a rerun
stopped is unread there). {cost} Per rule, of the runs read so far:

| rule | permanent | temporary | none | label moved from the stored one |
| --- | --- | --- | --- | --- |
{rows_md}

Reruns go in `rerun_order`: {", ".join(whole)} whole first, then every other run in run-hash order, so that
the runs before the first unread one are an outcome-blind sample of every study: that read prefix holds
{len(prefix)} of the {len(to_read)} runs now (runs read out of turn, such as the label study's, wait for
theirs). Nothing in `data/` is changed here: `studies/apply_labels.py --rule NAME` writes the chosen rule's
labels once every run is read, and `--read-prefix` writes them on the read prefix alone (`applied/`).
""")
    check.to_csv(out / "full_pipe_check.csv", index=False)
    early.to_csv(out / "early_decision_check.csv", index=False)
    (out / "study.json").write_text(json.dumps({
        "command": command, "fiberdesign_version": __version__, "rerun_rules": {
            "full_pipe": FULL_PIPE, "check": "to the end of injection", "check_every": CHECK_EVERY,
            "check_cut": CHECK_CUT,
            "check_phases": [{"from_runs_read": start, "one_in": every, "runs_on_to": "the end of injection"
                              if to == "end" else STRICTEST} for start, every, to in CHECK_PHASES]},
        "rules": RULES,
        "runs_to_read": len(to_read), "reruns": len(table), "read_prefix": len(prefix),
        "full_pipe_check": {"runs": len(check), "agree": int(check.agree.sum()) if len(check) else 0,
                            "blind_runs": int(check.blind.sum()) if len(check) else 0,
                            "blind_agree": int((check.agree & check.blind).sum()) if len(check) else 0},
        "early_decision_check": {"runs": len(early), "agree": int(early.agree.sum()), "blind_runs": len(blind),
                                 "blind_agree": int(blind.agree.sum())}},
        indent=2))
    return summary


# the tables are rewritten after a rerun at most this often (a write took 4 s of a core, 5-10 % of one when
# reruns finish every 40-70 s; a rerun whose write is skipped is in its folder, and the last write has it)
WRITE_EVERY_S = 300.0
SEEN_AT_FULL_PIPE = "seen_at_full_pipe_design.csv"  # the reruns read when the full-pipe rule was written
SEEN_AT_QUIET = LABEL_STUDY / "seen_at_rule_design.csv"  # the label study's reruns read when the quiet rules were


def reached_end(done):
    """Per rerun: whether it was observed to the end of injection (its end's verdict, ``end_blocking``, set)."""
    import pandas as pd

    return done.end_blocking.map(lambda b: b is not None and b != "" and not pd.isna(b))


def decided_by_full_pipe(done):
    """Per rerun: whether the chosen rule decided it by its full-pipe reading (before the same rule without
    that reading, :data:`label_rule.STRICT_RULE`, decided it, or where that one never did)."""
    import pandas as pd

    chosen = pd.to_numeric(done[f"decided: {CHOSEN_RULE}"], errors="coerce")
    strict = pd.to_numeric(done[f"decided: {STRICT_RULE}"], errors="coerce")
    return chosen.notna() & (strict.isna() | (chosen < strict - 1e-9))


def early_decision_check(done, seen_full_pipe: set = frozenset(), seen_quiet: set = frozenset()):
    """Every rerun observed to the end of injection that the chosen rule decided before it (a permanent plug,
    by its 0.3 s quiet reading or by a full pipe: ``reading``), with the end's verdict (``end_blocking``),
    whether the two agree, and whether the rerun was read after that reading was written (``blind``: the
    quiet readings after the label study's ``seen_quiet`` reruns, the full-pipe one after ``seen_full_pipe``
    and after every label-study rerun). The issue's test of the early decision: ``early_decision_check.csv``."""
    import pandas as pd

    columns = ["run", "studies", "source", "reading", "decided_at_s", "injection_time_s", "end_blocking", "agree",
               "blind"]
    if not len(done):
        return pd.DataFrame(columns=columns)
    chosen = pd.to_numeric(done[f"decided: {CHOSEN_RULE}"], errors="coerce")
    end = pd.to_numeric(done.injection_time_s, errors="coerce")
    early = reached_end(done) & chosen.notna() & (chosen < end - 1e-9)
    rows = done[early]
    by_fill = decided_by_full_pipe(done)[early]
    reading = by_fill.map({True: "full pipe", False: "0.3 s quiet outlet"})
    from_label_study = rows.source == "label study"
    blind = ~rows.run.isin(list(seen_quiet)) & ~(by_fill & (rows.run.isin(list(seen_full_pipe)) | from_label_study))
    end_blocking = rows.end_blocking.map(lambda b: str(b) == "True")
    return pd.DataFrame({"run": rows.run, "studies": rows.studies, "source": rows.source, "reading": reading,
                         "decided_at_s": chosen[early], "injection_time_s": end[early], "end_blocking": end_blocking,
                         "agree": (rows[f"label: {CHOSEN_RULE}"] == "permanent") == end_blocking,
                         "blind": blind}, columns=columns)


def full_pipe_check(done, seen: set = frozenset()):
    """The reruns observed to the end of injection in which a plug filled the pipe first (the full-pipe
    reading decided them), with that reading's label against the end of injection (``agree``) and whether
    the rule was written after the rerun was read (``blind``: not in ``seen``)."""
    import pandas as pd

    if not len(done):
        return pd.DataFrame(columns=["run", "studies", "full_pipe_at_s", "end_blocking", "agree", "blind"])
    by_fill = reached_end(done) & decided_by_full_pipe(done)
    rows = done[by_fill]
    return pd.DataFrame({"run": rows.run, "studies": rows.studies,
                         "full_pipe_at_s": pd.to_numeric(rows[f"decided: {CHOSEN_RULE}"], errors="coerce"),
                         "end_blocking": rows.end_blocking.astype(bool),
                         "agree": (rows[f"label: {CHOSEN_RULE}"] == "permanent") == rows.end_blocking.astype(bool),
                         "blind": ~rows.run.isin(list(seen))})


def repeats_stored(series, row: dict, stored) -> bool:
    """Whether a rerun repeats its stored run: the stored (campaign) rule gives it the stored label, and a
    permanent one within two observations of the stored stop."""
    import numpy as np

    label, at = row["label: campaign rule (0.1 s)"], row["decided: campaign rule (0.1 s)"]
    if label != stored.outcome:
        return False
    if stored.outcome != "permanent":
        return True
    interval = float(np.median(np.diff(series.time))) if len(series) > 1 else 0.0
    return at is not None and abs(at - stored.simulated_time_s) <= 2 * interval + 1e-9


def rerun_order(runs) -> list[str]:
    """Runs (rows with ``run`` and ``studies``, ";"-joined) in the order they are rerun: those of
    :data:`WHOLE_FIRST` studies first, then the rest, each part in run-hash order (a random permutation that
    knows nothing of the outcomes, so that every prefix is an outcome-blind sample)."""
    later = runs.studies.map(lambda names: not set(names.split(";")) & set(WHOLE_FIRST))
    return runs.assign(later=later).sort_values(["later", "run"]).run.tolist()


def read_prefix(order: list[str], read) -> list[str]:
    """The runs of ``order`` (:func:`rerun_order` of every run to read) before the first one not in ``read``:
    the part of the relabel that is an outcome-blind sample (a run read out of turn waits for its turn)."""
    read = set(read)
    return list(takewhile(lambda run: run in read, order))


def main() -> None:
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from tqdm import tqdm

    from fiberdesign.provenance import script_command
    from fiberdesign.surrogate.dataset import shipped_run_roots

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="studies/results/relabel")
    parser.add_argument("--runs", required=True, help="folder for the reruns (kept; a rerun resumes)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--dry-run", action="store_true", help="print the runs and their estimated cost only")
    parser.add_argument("--shard", default="0/1", help="K/N: rerun every N-th run from the K-th")
    parser.add_argument("--tables-only", action="store_true", help="write the tables from the finished reruns")
    args = parser.parse_args()

    out, root = Path(args.out), Path(args.runs)
    to_read, scenes = runs_to_read(shipped_run_roots())
    kinds = to_read.outcome.value_counts()
    print(f"{len(to_read)} runs to read (one per scene: {kinds.get('permanent', 0)} permanent, "
          f"{kinds.get('temporary', 0)} temporary, {kinds.get('none', 0)} none as stored); stored runs took "
          f"{to_read.wall_time_s.sum() / 3600:.1f} core-hours; rerun to the end of injection at most "
          f"{to_read.estimated_s.sum() / 3600:.1f} (accumulating_cost)", file=sys.stderr)
    if args.dry_run:
        print(to_read.groupby(to_read.studies.str.split(";").str[0]).agg(
            runs=("run", "size"), stored_core_h=("wall_time_s", lambda w: w.sum() / 3600)).round(2).to_string())
        return
    shard, shards = (int(k) for k in args.shard.split("/"))
    done = set()
    if (out / "runs.csv").exists():
        import pandas as pd

        done = set(pd.read_csv(out / "runs.csv").run)
    borrowed = restore(LABEL_STUDY)
    left = to_read[~to_read.run.isin(list(borrowed))]
    order = rerun_order(left)
    jobs = {str(root / run): scenes[run].to_dict() for i, run in enumerate(order) if i % shards == shard
            and run not in done
            and not ((root / run / "result.json").exists() or (root / run / "failed.json").exists())}
    command = script_command(leave_out=["--tables-only"])
    read = {}  # the rows replayed so far, kept between the writes
    if jobs and not args.tables_only:
        with ProcessPoolExecutor(max_workers=max(1, args.workers)) as pool:
            futures = {pool.submit(rerun, folder, scene, rerun_rule(Path(folder).name)): folder
                       for folder, scene in jobs.items()}
            bar = tqdm(total=len(to_read), initial=len(to_read) - len(jobs), desc="reruns", unit="run",
                       file=sys.stderr)
            written = time.monotonic()
            for future in as_completed(futures):
                bar.set_postfix_str(f"{Path(futures[future]).name}: {future.result()}")
                bar.update()
                if time.monotonic() - written >= WRITE_EVERY_S:  # an interruption keeps them (and the folders)
                    write_tables(to_read, scenes, root, out, command, borrowed, read)
                    written = time.monotonic()
            bar.close()
    print(write_tables(to_read, scenes, root, out, command, borrowed, read).to_string(index=False))


if __name__ == "__main__":
    main()
