"""Give the shipped run folders the labels of a chosen outcome rule, read on the relabel study's reruns.

Usage::

    python studies/apply_labels.py --rule "0.3 s, quiet outlet and end, or a full pipe" [--data data]
        [--read-prefix] [--dry-run]

``studies/relabel.py`` reran every shipped run (same scene and seed, today's
code; a rerun is a fresh draw, so every scene, whatever its stored outcome)
and kept the columns the rules read. For the rule ``--rule`` (a name of
:data:`label_rule.RULES`), this step replays it on each rerun's series
(:func:`label_rule.read_outcome`) and rewrites the ``result.json`` of every
shipped folder of that scene (campaign, its batches and the exported
studies): outcome, time to bridge and fibers in the plug become the rerun's
under the rule, ``metadata.criteria`` the rule's, and ``metadata.relabelled``
records the command, the version, the rule, the stored values and the
rerun's own (source, stop, wall time); the rest of the metadata stays the
stored run's, so every shipped label names the rule that
:func:`fiberdesign.surrogate.dataset.gather` checks. A folder already relabelled keeps its
first stored values, so the step can be repeated. A scene whose rerun failed
(unstable with today's code) is labelled "failed", with the cause in
``metadata.relabelled.failed``: it is reported and left out of training, never
given its stored label as if today's code had confirmed it.

It refuses, before writing anything, unless every run to read has been
rerun, and unless the rule is the one new runs use (the defaults of
:class:`fiberdesign.outcome.OutcomeCriteria`), so that shipped and new labels
mean the same. Writes into ``--out`` (default
``studies/results/relabel/applied``): ``moved.csv`` (one row per shipped
folder read: stored and new label), ``verdicts.csv`` and ``README.md`` (the
Table 3 verdicts and Fig. 14 cells and least loading of every exported
study, on the stored labels and on the applied ones) and ``applied.json``.
``--dry-run`` writes the same tables into ``--out`` from what has been read so
far and leaves ``data/`` alone.

``--read-prefix`` applies the labels to the relabel's read prefix only
(:func:`relabel.read_prefix`: the Fig. 14 study, then every run in run-hash
order up to the first unread one, an outcome-blind sample of every study)
while the rest is still being read; the other folders keep their stored
labels, which ``fiberdesign train --leave-out-other-rules`` leaves out by
name, and the verdicts are those of the prefix's runs, stored and applied.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from label_rule import RULES, read_outcome, restore, rule_criteria

RELABEL = Path("studies/results/relabel")
LABEL_STUDY = Path("studies/results/label_rule")


def new_labels(relabel: Path, label_study: Path, scenes: dict, criteria) -> dict:
    """{run: read_outcome(...) plus source, rerun stop and wall time} of every rerun the relabel study
    recorded (its own series, or the label study's for the runs it borrowed); a rerun that failed (unstable
    with today's code) has outcome "failed" and its reason under ``failed``."""
    import pandas as pd

    own, borrowed = restore(relabel), restore(label_study)
    labels = {}
    for row in pd.read_csv(relabel / "runs.csv", keep_default_na=False).to_dict("records"):
        run = row["run"]
        if row.get("failed"):  # unstable under today's code: no label, its cause instead (never a result)
            labels[run] = {"outcome": "failed", "failed": row["failed"], "time_to_bridge_s": None,
                           "fibers_in_plug": 0, "decided_at_s": None, "fibers_before_bridging": math.nan,
                           "fibers_before_permanent": math.nan, "source": "rerun", "rerun_stop_s": None,
                           "rerun_wall_s": None}
            continue
        series = (borrowed if row["source"] == "label study" else own)[run][1]
        labels[run] = {**read_outcome(series, scenes[run], criteria), "source": row["source"],
                       "rerun_stop_s": float(series.time.iloc[-1]), "rerun_wall_s": float(row["rerun_wall_s"])}
    return labels


def relabelled_record(record: dict, new: dict, rule: str, criteria, command: str, version: str) -> dict:
    """A result.json record with the label of its rerun under the rule (``new``, :func:`new_labels`). The
    stored values stay under ``metadata.relabelled.stored`` (the first ones, when the record was relabelled
    before) and ``metadata.criteria`` becomes the rule's. A failed rerun gives outcome "failed" with its
    cause in ``metadata.relabelled.failed``: training leaves it out and says why."""
    meta = dict(record["metadata"])
    stored = meta.get("relabelled", {}).get("stored") or {
        "outcome": record["outcome"], "time_to_bridge_s": record["time_to_bridge_s"],
        "fibers_in_plug": record["fibers_in_plug"], "criteria": meta.get("criteria"),
        "simulated_time_s": meta.get("simulated_time_s")}
    meta["criteria"] = criteria.as_dict()
    meta["relabelled"] = {"command": command, "fiberdesign_version": version, "rule": rule, "stored": stored}
    meta["relabelled"]["rerun"] = {"source": new["source"], "stop_s": new["rerun_stop_s"],
                                   "wall_time_s": new["rerun_wall_s"], "decided_at_s": new["decided_at_s"]}
    meta["relabelled"]["meaning"] = ("the outcome of a rerun of this scene and seed with the code of the "
                                     "relabel study, read by the rule; the rest of the metadata is the stored run's")
    if new["outcome"] == "failed":  # the rerun went unstable: this scene has no label under today's code
        meta["relabelled"]["failed"] = new["failed"]
        meta["relabelled"]["meaning"] = ("a rerun of this scene and seed with the code of the relabel study "
                                         "failed (relabelled.failed: its cause), so the scene has no label under "
                                         "the rule; the stored values are under relabelled.stored")
    return {**record, "outcome": new["outcome"], "time_to_bridge_s": new["time_to_bridge_s"],
            "fibers_in_plug": int(new["fibers_in_plug"]), "metadata": meta}


def study_rows(data: Path):
    """(study name, kind, its runs.csv as a DataFrame) of every exported Fig. 14 and Table 3 study."""
    import pandas as pd

    from export_runs import study_kind

    for export in sorted((data / "studies").glob("*/export.json")):
        folder = Path(json.loads(export.read_text())["study"])
        kind, _ = study_kind(folder)
        if kind in ("fig14", "table3"):
            runs = pd.read_csv(folder / "runs.csv")
            yield export.parent.name, kind, runs.assign(run=runs.folder.map(lambda f: Path(f).name))


def with_labels(runs, labels: dict):
    """A study's runs with the outcome and fibers before bridging of ``labels`` where it holds the run."""
    runs = runs.copy()
    for column in [c for c in ("outcome", "fibers_before_bridging", "fibers_before_permanent") if c in runs]:
        runs[column] = [labels[r][column] if r in labels else value for r, value in zip(runs.run, runs[column])]
    return runs


def verdicts(data: Path, labels: dict, only_labelled: bool = False):
    """One row per Table 3 factor and Fig. 14 rate of every exported study: stored against applied (on the
    runs ``labels`` holds alone, stored and applied, with ``only_labelled``)."""
    import pandas as pd

    from bridging_statistics import logistic_half_point
    from table3 import trend_table

    rows = []
    for study, kind, runs in study_rows(data):
        if only_labelled:
            runs = runs[runs.run.isin(list(labels))].reset_index(drop=True)
            if runs.empty:
                continue
        after = with_labels(runs, labels)
        if kind == "table3":
            for (_, b), (_, a) in zip(trend_table(runs).iterrows(), trend_table(after).iterrows()):
                counts = {f"{when}_{lvl}": f"{t[f'permanent_runs_{lvl}']}/{t[f'runs_{lvl}']}"
                          for when, t in (("stored", b), ("applied", a)) for lvl in ("low", "base", "high")}
                rows.append({"study": study, "kind": kind, "item": b.factor, **counts, "stored_p": b.p_value,
                             "applied_p": a.p_value, "stored": b.verdict, "applied": a.verdict})
        else:
            for rate in sorted(runs.rate.unique()):
                row = {"study": study, "kind": kind, "item": f"rate {rate:g} kg/s"}
                for when, table in (("stored", runs), ("applied", after)):
                    ok = table[(table.rate == rate) & (table.outcome != "failed")]
                    bridged = ok.outcome == "permanent"
                    cells = ok.assign(bridged=bridged).groupby("loading").bridged.agg(["sum", "size"])
                    row[f"{when}_cells"] = " ".join(f"{lo:g}:{int(c['sum'])}/{int(c['size'])}"
                                                    for lo, c in cells.iterrows())
                    fit = logistic_half_point(ok.loading, bridged) if bridged.any() else {}
                    row[f"{when}_half_loading"] = fit.get("value", math.nan)
                    row[f"{when}_half_loading_95"] = (f"{fit['low']:.1f}-{fit['high']:.1f}" if fit else "")
                rows.append(row)
    return pd.DataFrame(rows)


def write_report(out: Path, moved, table, rule: str, command: str, applied: bool, prefix: int | None = None,
                 runs: int = 0) -> None:
    """README.md of the applied labels: what moved, per study, and the verdicts before and after."""
    out.mkdir(parents=True, exist_ok=True)
    moved.to_csv(out / "moved.csv", index=False)
    table.to_csv(out / "verdicts.csv", index=False)
    per_study = moved.groupby("study").agg(read=("run", "size"),
                                           moved=("moved", "sum"),
                                           permanent_before=("stored_outcome", lambda s: int((s == "permanent").sum())),
                                           permanent_after=("outcome", lambda s: int((s == "permanent").sum())))
    lines = [f"| {s} | {r.read} | {r.permanent_before} | {r.permanent_after} | {r.moved} |"
             for s, r in per_study.iterrows()]
    t3 = table[table.kind == "table3"] if len(table) else table
    t3_lines = [f"| {r.study} | {r.item} | {r.stored_low} / {r.stored_base} / {r.stored_high}, p {r.stored_p:.2g}, "
                f"{r.stored} | {r.applied_low} / {r.applied_base} / {r.applied_high}, p {r.applied_p:.2g}, "
                f"{r.applied} |" for r in t3.itertuples()]
    f14 = table[table.kind == "fig14"] if len(table) else table
    f14_lines = [f"| {r.study} | {r.item} | {r.stored_cells} | {r.stored_half_loading:.1f} "
                 f"({r.stored_half_loading_95}) | {r.applied_cells} | {r.applied_half_loading:.1f} "
                 f"({r.applied_half_loading_95}) |"
                 for r in f14.itertuples()]
    failed = moved[moved.outcome == "failed"] if len(moved) else moved
    failed_text = ("" if not len(failed) else
                   f" {failed.run.nunique()} scene(s) failed when rerun with today's code and are labelled "
                   "\"failed\" (left out of training, their cause in `metadata.relabelled.failed`): "
                   + "; ".join(f"{r.run} ({r.study}, stored {r.stored_outcome}): {r.reason}"
                               for r in failed.drop_duplicates("run").itertuples()) + ".")
    state = ("applied to `data/`" if applied else
             "**not applied** (`--dry-run`: what applying would do, from the reruns read so far)")
    if prefix is not None:
        state += (f", on the relabel's read prefix only: {prefix} of {runs} runs (the Fig. 14 study, then run-hash "
                  "order: an outcome-blind sample); the other folders keep their stored labels, and the "
                  "verdicts below are those of the prefix's runs")
    (out / "README.md").write_text(f"""# Labels of the rule "{rule}" on the shipped runs (issue 21)

Made by `{command}`: {state}.{failed_text} Per shipped folder (`moved.csv`; a scene shared by two studies
counts in each):

| study | read | permanent, stored | permanent, applied | label moved |
| --- | --- | --- | --- | --- |
{chr(10).join(lines)}

Table 3 verdicts (permanent runs low / base / high, Fisher's exact test of low against high, `verdicts.csv`):

| study | factor | stored labels | applied labels |
| --- | --- | --- | --- |
{chr(10).join(t3_lines)}

Fig. 14 cells (loading g/L: permanent/runs) and the loading at which half the runs bridge (logistic fit in
ln loading, 95 % bootstrap interval):

| study | rate | stored labels | half, stored | applied labels | half, applied |
| --- | --- | --- | --- | --- | --- |
{chr(10).join(f14_lines)}
""")


def main() -> None:
    import pandas as pd

    from fiberdesign import __version__
    from fiberdesign.outcome import OutcomeCriteria
    from fiberdesign.outputs import write_atomic
    from fiberdesign.provenance import script_command
    from relabel import read_prefix, rerun_order, runs_to_read
    from fiberdesign.surrogate.dataset import run_folders, shipped_run_roots

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rule", required=True, choices=list(RULES), help="the rule whose labels to apply")
    parser.add_argument("--data", default="data", help="the shipped data folder")
    parser.add_argument("--relabel", default=str(RELABEL), help="the relabel study's tables")
    parser.add_argument("--label-study", default=str(LABEL_STUDY), help="the label study's tables")
    parser.add_argument("--out", default=str(RELABEL / "applied"))
    parser.add_argument("--read-prefix", action="store_true", help="apply to the relabel's read prefix only (an "
                        "outcome-blind sample) while the rest is read; the other folders keep their labels")
    parser.add_argument("--dry-run", action="store_true", help="write the report from the reruns read so far; "
                        "leave data/ alone")
    args = parser.parse_args()
    command = script_command()
    criteria, data = rule_criteria(args.rule), Path(args.data)
    if criteria != OutcomeCriteria() and not args.dry_run:
        sys.exit(f"apply_labels: --rule must be the rule new runs use (OutcomeCriteria's defaults "
                 f"{OutcomeCriteria().as_dict()}); got {args.rule!r} = {criteria.as_dict()}")
    to_read, scenes = runs_to_read(shipped_run_roots(data))
    labels = new_labels(Path(args.relabel), Path(args.label_study), scenes, criteria)
    if args.read_prefix:  # the blind part; a rerun read out of turn (or failed) waits for the prefix to reach it
        read = pd.read_csv(Path(args.relabel) / "runs.csv").run
        prefix = set(read_prefix(rerun_order(to_read), read))
        labels = {run: label for run, label in labels.items() if run in prefix}
    missing = sorted(set(to_read.run) - set(labels))
    if missing and not args.dry_run and not args.read_prefix:
        sys.exit(f"apply_labels: every run to read must have been rerun (finished or failed); {len(missing)} of "
                 f"{len(to_read)} have not (e.g. {missing[0]}): finish studies/relabel.py first")
    moved = []
    for folder in run_folders(shipped_run_roots(data)):
        if not (folder / "result.json").exists() or folder.name not in labels:
            continue  # failed as stored (no label to replace), or not read yet (a dry run)
        record = json.loads((folder / "result.json").read_text())
        new = relabelled_record(record, labels[folder.name], args.rule, criteria, command, __version__)
        stored = new["metadata"]["relabelled"]["stored"]["outcome"]
        moved.append({"study": folder.parents[1].name, "run": folder.name, "stored_outcome": stored,
                      "outcome": new["outcome"], "moved": stored != new["outcome"],
                      "source": labels[folder.name]["source"], "reason": labels[folder.name].get("failed", "")})
        if not args.dry_run:
            write_atomic(folder / "result.json", json.dumps(new, indent=2))
    moved = pd.DataFrame(moved, columns=["study", "run", "stored_outcome", "outcome", "moved", "source", "reason"])
    write_report(Path(args.out), moved, verdicts(data, labels, only_labelled=args.read_prefix), args.rule, command,
                 applied=not args.dry_run, prefix=len(labels) if args.read_prefix else None, runs=len(to_read))
    (Path(args.out) / "applied.json").write_text(json.dumps({
        "command": command, "fiberdesign_version": __version__, "rule": args.rule, "criteria": criteria.as_dict(),
        "applied": not args.dry_run, "read_prefix": args.read_prefix, "runs_to_read": len(to_read),
        "read": len(labels),
        "folders": len(moved), "moved": int(moved.moved.sum())}, indent=2))
    print(f"{len(moved)} shipped folders of {len(labels)} reruns read ({len(to_read)} to read): "
          f"{int(moved.moved.sum())} labels {'moved' if not args.dry_run else 'would move'}; report in {args.out}")


if __name__ == "__main__":
    main()
