"""Campaigns: run every scene of a sampling plan, resumably, on local processes or a Dask cluster.

``run_campaign(plan, "runs/")`` writes ``runs/campaign.json`` (the plan as read,
its base scene, the command and version) and one folder per run,
``runs/runs/<scene key>/``, named by :func:`fiberdesign.batch.scene_key` (seed
included), so a rerun skips what is finished and two plans that ask for the
same scene share its run. A run folder appears only once complete (the run
writes a hidden ``.NAME.partial`` folder and renames it); a run that fails or
goes unstable leaves ``failed.json`` with its reason and is not retried unless
``retry_failed``. Killed at any moment, a campaign loses at most its runs in
flight. Distribution is Dask's: with ``scheduler="tcp://host:8786"`` the runs
are submitted to that cluster's workers (which must have fiberdesign
installed and see the output folder); without it, ``workers`` local
processes run them.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from fiberdesign.batch import FAILED, scene_key
from fiberdesign.errors import InputError

RECORD = "campaign.json"


def _run(folder: str, scene_dict: dict, in_flight=None) -> dict:
    """One run (in a worker); a short row for the progress bar. Never raises for a failed run."""
    from fiberdesign.batch import run_one

    row = run_one(folder, scene_dict, in_flight)
    return {"folder": folder, "outcome": row["outcome"], "reason": row.get("reason", "")}


def record_batch(out: Path, plan, command: str | None, runs: list[str]) -> None:
    """Add a batch (its command, version, plan, base scene and run names) to the campaign record of ``out``
    (:data:`RECORD`), once: the same plan and runs again are not added twice, but a resume by another command
    (the folder moved, other workers) is listed under the batch's ``resumed_by``."""
    import tomli_w

    from fiberdesign.provenance import cli_command
    from fiberdesign.version import __version__

    record_path = out / RECORD
    record = json.loads(record_path.read_text()) if record_path.exists() else {"batches": []}
    batch = {"command": command or cli_command(sys.argv[1:]), "fiberdesign_version": __version__,
             "plan": tomli_w.dumps(plan.source) if plan.source else None, "base_scene": plan.base.to_dict(),
             "runs": runs}
    same = [b for b in record["batches"] if b.get("plan") == batch["plan"] and b.get("runs") == runs]
    if not same:
        record["batches"].append(batch)
    elif batch["command"] not in [same[0]["command"], *same[0].get("resumed_by", [])]:
        same[0].setdefault("resumed_by", []).append(batch["command"])
    tmp = record_path.with_name(RECORD + ".tmp")
    tmp.write_text(json.dumps(record, indent=2))
    tmp.replace(record_path)


def run_scenes(scenes, out: str | Path, *, workers: int = 2, scheduler: str | None = None,
               retry_failed: bool = False, progress: bool = True, label: str = "campaign") -> list[Path]:
    """Run ``scenes`` into ``out/runs/<key>/`` (skipping finished ones); return their folders in order."""
    from tqdm import tqdm

    runs_dir = Path(out) / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    folders = [runs_dir / scene_key(scene) for scene in scenes]
    todo = []
    seen = set()
    for folder, scene in zip(folders, scenes):
        if folder in seen:
            continue
        seen.add(folder)
        if (folder / "result.json").exists() or ((folder / FAILED).exists() and not retry_failed):
            continue
        todo.append((str(folder), scene.to_dict()))
    bar = tqdm(total=len(seen), initial=len(seen) - len(todo), desc=label, unit="run", file=sys.stderr,
               disable=not (progress and todo))
    failed = 0

    def done(row):
        nonlocal failed
        failed += row["outcome"] == "failed"
        bar.last_done = f"{Path(row['folder']).name}: {row['outcome']}" + (f", {failed} failed" if failed else "")
        bar.set_postfix_str(bar.last_done)
        bar.update()

    if todo and scheduler:
        try:
            from distributed import Client, as_completed
        except ImportError:
            raise InputError("--scheduler", "Dask distributed installed (pip install 'fiberdesign[dask]')",
                             scheduler) from None
        with Client(scheduler) as client:
            futures = client.map(_run, *zip(*todo), pure=False)
            for future in as_completed(futures):
                done(future.result())
    elif todo:
        # the engine is imported before the workers fork, so they all run the code this process loaded
        from concurrent.futures import ProcessPoolExecutor

        import fiberdesign.run  # noqa: F401
        from fiberdesign.batch import InFlight, follow

        in_flight = InFlight()  # local workers show where their runs have got to (a Dask cluster: finished only)
        try:
            with ProcessPoolExecutor(max_workers=max(1, workers)) as pool:
                follow([pool.submit(_run, *job, in_flight.status) for job in todo], lambda f: done(f.result()), bar,
                       in_flight)
        finally:
            in_flight.close()
    bar.close()
    return folders


def run_campaign(plan, out: str | Path, *, workers: int = 2, scheduler: str | None = None,
                 retry_failed: bool = False, progress: bool = True, command: str | None = None) -> list[Path]:
    """Run every scene of ``plan`` (a :class:`~fiberdesign.surrogate.plan.SamplingPlan`) into ``out``."""
    from fiberdesign.version import __version__
    from fiberdesign.outputs import check_campaign_folder, mark_folder

    out = check_campaign_folder(out, "out")
    out.mkdir(parents=True, exist_ok=True)
    mark_folder(out, "campaign", __version__)
    scenes = [scene for _, _, scene in plan.scenes()]
    record_batch(out, plan, command, [scene_key(s) for s in scenes])
    return run_scenes(scenes, out, workers=workers, scheduler=scheduler, retry_failed=retry_failed,
                      progress=progress)
