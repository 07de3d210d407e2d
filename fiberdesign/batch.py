"""Many bridging runs, one folder each: resumable, failures recorded, local worker processes.

``run_all([(folder, scene), ...], workers=2)`` runs every scene whose folder
holds no result yet (studies name folders by :func:`scene_key`, so that two
studies asking for the same scene share one run) and returns one summary row per scene (a pandas
DataFrame). A run folder is complete only once ``result.json`` is in it (the
run writes its folder atomically); a run that raises is recorded as
``outcome = "failed"`` with its reason in ``failed.json`` and is not retried
on a rerun unless ``retry_failed``. Studies and benchmarks build on this;
distributed campaigns (Dask) come with the surrogate.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path
from typing import TYPE_CHECKING, Iterable

from .outcome import ends_plugged
from .outputs import FAILED

if TYPE_CHECKING:
    from .scene import Scene


# fields added after the first campaigns: left out of a scene's name while they hold their default,
# so that the runs of older scenes keep their names
LATER_FIELDS = (("operation", "flocculation_time"), ("fiber", "stiffness_calibration"),
                ("numerics", "coupling_solid_fraction"), ("numerics", "coupling_tolerance"),
                ("numerics", "coupling_resolution"), ("numerics", "flow_resolution"),
                ("numerics", "rotational_inertia"), ("numerics", "bond_shear_softening"),
                ("fiber", "sphere_spacing"))


def scene_key(scene: "Scene") -> str:
    """12 hex digits naming a scene (seed included); floats to 10 significant digits, so that
    0.5 x 20 g/L and 10 g/L name the same run."""
    def canonical(value):
        if isinstance(value, float):
            return float(f"{value:.10g}")
        if isinstance(value, dict):
            return {k: canonical(v) for k, v in sorted(value.items())}
        if isinstance(value, list):  # a blend's particle species
            return [canonical(v) for v in value]
        return value

    from .scene import Scene

    data, defaults = scene.to_dict(), Scene().to_dict()
    data["numerics"]["preset"] = "custom"  # the knobs' values are in the key: a preset names the same run
    for part, name in LATER_FIELDS:
        if data[part].get(name) == defaults[part][name]:
            del data[part][name]
    text = json.dumps(canonical(data), sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()[:12]


def summary_row(folder: Path) -> dict | None:
    """The summary of a finished (or failed) run folder, or None when it holds neither."""
    from .run import RunResult

    folder = Path(folder)
    if (folder / "result.json").exists():
        result = RunResult.load(folder)
        meta = result.metadata
        series = result.series
        def entered_by(time):  # fibers that had entered at ``time`` (all of them for None)
            if time is None or series.empty:
                return meta["fibers_injected"]
            entered = series.fibers_injected[series.time <= time + 1e-12]
            return int(entered.max()) if len(entered) else 0

        starts = [t for kind, t in meta.get("events", []) if kind == "bridged"]
        holding = starts[-1] if ends_plugged(result.outcome) and starts else None  # start of the plug that held
        return {"folder": str(folder), "seed": result.scene.seed, "outcome": result.outcome,
                "time_to_bridge_s": result.time_to_bridge, "fibers_in_plug": result.fibers_in_plug,
                "wall_time_s": meta["wall_time_s"], "simulated_time_s": meta["simulated_time_s"],
                "fibers_injected": meta["fibers_injected"],
                "fibers_before_bridging": entered_by(result.time_to_bridge),
                "fibers_before_permanent": entered_by(holding),
                "mean_largest_cluster": _mean_before(series, "largest_cluster", result.time_to_bridge), "reason": ""}
    if (folder / FAILED).exists():
        return json.loads((folder / FAILED).read_text())
    return None


def _mean_before(series, column: str, time) -> float:
    """Mean of ``column`` over the observations before ``time`` (all of them for None); NaN if none."""
    if series.empty or column not in series:
        return float("nan")
    before = series[column] if time is None else series[column][series.time < time]
    return float(before.mean()) if len(before) else float("nan")


REPORT_EVERY = 1.0  # s of wall time between a run's reports of where it has got to


class InFlight:
    """Where each run in flight has got to, shared by the worker processes and the progress bar.

    A worker's run reports its simulated time (of its limit), fibers injected and held after each
    observation, at most once a second of wall time (:data:`REPORT_EVERY`), into a dict that a :class:`multiprocessing.Manager`
    serves; :meth:`text` is the bar's line: "running 2a1a3267 0.42/1.30 s sim (310 fibers, 3 held)".
    """

    def __init__(self):
        from multiprocessing import Manager

        self._manager = Manager()
        self.status = self._manager.dict()

    def text(self, limit: int = 3) -> str:
        # one call to the manager: dict(proxy) reads the keys, then each value, and a run that ends in between
        # has popped its key (KeyError: it killed a 64-run campaign at run 58)
        items = sorted(self.status.items())
        shown = [f"{name[:8]} {t:.2f}/{end:.2f} s sim ({injected} fibers, {held} held)"
                 for name, (t, end, injected, held) in items[:limit]]
        more = f" +{len(items) - limit}" if len(items) > limit else ""
        return f"running {', '.join(shown)}{more}" if shown else ""

    def close(self) -> None:
        self._manager.shutdown()


class RunReporter:
    def __init__(self, status, name: str, every: float):
        self.status, self.name, self.every, self.last = status, name, every, 0.0

    def __call__(self, row: dict) -> None:
        now = time.monotonic()
        if now - self.last >= self.every:
            self.last = now
            self.status[self.name] = (float(row["time"]), float(row.get("max_time") or 0.0),
                                      int(row["fibers_injected"]), int(row.get("fibers_held", 0)))


def follow(futures, on_done, bar, in_flight: InFlight | None, poll: float = 1.0) -> None:
    """Wait for ``futures``, calling ``on_done(future)`` as each finishes, and show the runs in flight on
    ``bar`` (a tqdm bar) every ``poll`` s beside the last finished run's line (``bar.last_done``)."""
    pending = set(futures)
    while pending:
        finished, pending = wait(pending, timeout=poll, return_when=FIRST_COMPLETED)
        for future in finished:
            on_done(future)
        if in_flight is not None:
            line = "; ".join(t for t in (getattr(bar, "last_done", ""), in_flight.text()) if t)
            bar.set_postfix_str(line, refresh=True)


@contextlib.contextmanager
def job_environment(variables: dict[str, str] | None):
    """Environment ``variables`` (``{"FIBERDESIGN_FORCES": "hook"}``) set for one job, the process's own put back
    after it."""
    before = {name: os.environ.get(name) for name in variables or {}}
    os.environ.update(variables or {})
    try:
        yield
    finally:
        for name, value in before.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def run_one(folder: str, scene_dict: dict, in_flight=None, environment: dict[str, str] | None = None) -> dict:
    """Run one scene into ``folder`` (run_all skips finished ones); never raises for a failed run.
    ``in_flight``: the ``status`` dict of an :class:`InFlight`, where the run reports where it has got to;
    ``environment``: variables set for this run only (:func:`job_environment`)."""
    import warnings

    warnings.simplefilter("ignore")
    from .outputs import mark_folder, write_atomic
    from .run import simulate
    from .scene import Scene

    folder_path = Path(folder)
    scene = Scene.from_dict(scene_dict)
    reporter = RunReporter(in_flight, folder_path.name, REPORT_EVERY) if in_flight is not None else None
    try:
        with job_environment(environment):
            simulate(scene, folder_path, plot=False, overwrite=True, progress=reporter)  # a failed run's, retried
    except Exception as err:  # recorded, never dropped
        row = {"folder": folder, "seed": scene.seed, "outcome": "failed", "time_to_bridge_s": None,
               "fibers_in_plug": 0, "wall_time_s": None, "simulated_time_s": None, "fibers_injected": None,
               "fibers_before_bridging": None, "fibers_before_permanent": None, "mean_largest_cluster": None,
               "reason": f"{type(err).__name__}: {err}"}
        folder_path.mkdir(parents=True, exist_ok=True)
        mark_folder(folder_path, "run")
        scene.to_toml(folder_path / "scene.toml")  # the failed scene, for datasets that list failures
        write_atomic(folder_path / FAILED, json.dumps(row, indent=2))
        return row
    finally:
        if in_flight is not None:
            in_flight.pop(folder_path.name, None)
    return summary_row(folder_path)


def run_all(jobs: Iterable[tuple[str | Path, "Scene"]], workers: int = 2, retry_failed: bool = False,
            label: str = "runs", environments: dict[str, dict[str, str]] | None = None):
    """Run ``(folder, scene)`` jobs on ``workers`` local processes, started in job order; one summary row per job,
    in job order. ``environments``: folder -> the environment variables of that job alone (runs that compute
    their forces on another path, ``FIBERDESIGN_FORCES``, side by side in one pool)."""
    import pandas as pd
    from tqdm import tqdm

    jobs = [(str(folder), scene.to_dict()) for folder, scene in jobs]
    environments = {str(folder): variables for folder, variables in (environments or {}).items()}
    rows: dict[str, dict] = {}
    todo = []
    for folder, scene in jobs:
        done = summary_row(Path(folder))
        if done is not None and not (retry_failed and done["outcome"] == "failed"):
            rows[folder] = done
        else:
            todo.append((folder, scene))
    bar = tqdm(total=len(jobs), initial=len(rows), desc=label, unit="run", file=sys.stderr,
               disable=not todo)
    if todo:
        in_flight = InFlight()

        def done(future):
            row = future.result()
            rows[futures[future]] = row
            bar.last_done = f"{Path(row['folder']).name}: {row['outcome']}"
            bar.set_postfix_str(bar.last_done)
            bar.update()

        try:
            with ProcessPoolExecutor(max_workers=max(1, workers)) as pool:
                futures = {pool.submit(run_one, folder, scene, in_flight.status, environments.get(folder)):
                           folder for folder, scene in todo}
                follow(futures, done, bar, in_flight)
        finally:
            in_flight.close()
    bar.close()
    return pd.DataFrame([rows[folder] for folder, _ in jobs])


def add_study_arguments(parser, out: str, seeds: int = 3) -> None:
    """The options every study script shares: --base, --out, --seeds, --first-seed, --workers, --runs."""
    parser.add_argument("--base", required=True, help="base scene TOML")
    parser.add_argument("--out", default=out, help=f"output folder (default {out})")
    parser.add_argument("--seeds", type=int, default=seeds, help=f"seeds per scene (default {seeds})")
    parser.add_argument("--first-seed", type=int, default=1,
                        help="seeds run from this one on (default 1); fresh seeds give an independent repeat")
    parser.add_argument("--workers", type=int, default=2, help="local worker processes (default 2)")
    parser.add_argument("--runs", help="folder of run folders, named by scene (default OUT/runs); studies that "
                        "share it share the runs they have in common")


def open_study(args) -> tuple["Scene", Path, Path]:
    """Base scene, output folder (created) and run-folder root from the shared study options."""
    from .scene import Scene

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    return Scene.from_toml(args.base), out, Path(args.runs) if args.runs else out / "runs"
