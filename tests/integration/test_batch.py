"""Many runs into folders: resumable, failures recorded with their reason and not retried."""

import json

import pytest

from fiberdesign import Scene
from fiberdesign.batch import FAILED, run_all

pytestmark = pytest.mark.engine

SHORT = Scene().replace(operation__injection_time=0.02)  # Table 4, 9 fibers
# a throat Reynolds number of 2e6: beyond the laminar flow model, refused before the engine starts
REFUSED = Scene().replace(fluid__viscosity="0.5 cP", operation__mass_flow_rate="5 kg/s")


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FIBERDESIGN_CACHE", str(tmp_path / "cache"))


def test_run_all_records_failures_and_a_rerun_runs_nothing_again(tmp_path):
    jobs = [(tmp_path / "ok", SHORT), (tmp_path / "bad", REFUSED)]
    first = run_all(jobs, workers=1)
    assert list(first.outcome) == ["none", "failed"]
    assert "throat Reynolds number" in first.reason[1] and first.reason[0] == ""
    recorded = json.loads((tmp_path / "bad" / FAILED).read_text())
    assert recorded["outcome"] == "failed" and "InputError" in recorded["reason"]
    stamp = (tmp_path / "ok" / "result.json").stat().st_mtime_ns
    again = run_all(jobs, workers=1)
    assert (tmp_path / "ok" / "result.json").stat().st_mtime_ns == stamp  # not run again
    assert again.drop(columns="wall_time_s").equals(first.drop(columns="wall_time_s"))
    assert again.wall_time_s[0] == first.wall_time_s[0]


def test_a_step_too_long_for_the_removals_is_refused_before_the_flow_or_the_engine(tmp_path):
    import time

    from fiberdesign import InputError
    from fiberdesign.run import simulate

    scene = Scene().replace(numerics__timestep_safety=1.0, numerics__drag_interval=20)
    start = time.perf_counter()
    with pytest.raises(InputError, match=r"timestep_safety, Numerics.drag_interval.*between removals.*20 steps"):
        simulate(scene, tmp_path / "run")
    assert time.perf_counter() - start < 2 and not (tmp_path / "run").exists()
    simulate(Scene().replace(numerics__timestep_safety=0.75, operation__injection_time=0.002), tmp_path / "ok")


def test_the_progress_bar_shows_the_run_in_flight(tmp_path, capsys):
    """A campaign's bar names each run in flight with its simulated time, not only finished runs; a run
    leaves the shared status when it ends (after its last line, the bar shows it finished, never running)."""
    long = SHORT.replace(operation__injection_time=0.3)  # about 5 s of wall time: several reports (0.1 s gave 2.4 s: one)
    run_all([(tmp_path / "long", long)], workers=1)
    err = capsys.readouterr().err
    times = [float(chunk.split("/")[0]) for chunk in err.split("running long ")[1:]]
    assert len(times) >= 2 and times == sorted(times) and " s sim (" in err
    assert "long: none" in err and "running long" not in err.rsplit("long: none", 1)[1]


def test_in_flight_text_lists_the_runs_and_their_progress():
    from fiberdesign.batch import InFlight, RunReporter

    in_flight = InFlight()
    try:
        report = RunReporter(in_flight.status, "2a1a32678608", every=0.0)
        report({"time": 0.42, "max_time": 1.3, "fibers_injected": 310, "fibers_held": 3})
        assert in_flight.text() == "running 2a1a3267 0.42/1.30 s sim (310 fibers, 3 held)"
        for name in ("b", "c", "d"):
            RunReporter(in_flight.status, name, 0.0)({"time": 0.1, "max_time": 1.0, "fibers_injected": 1})
        assert in_flight.text().endswith(" +1")
    finally:
        in_flight.close()


def test_in_flight_text_survives_runs_ending_while_it_reads():
    """A run that ends pops its entry while the bar reads the shared dict: reading it key by key then raised
    KeyError and killed a campaign (measured on this race: 162 of 300 key-by-key reads failed); text() reads
    it in one call to the manager, so 300 reads during the churn all succeed."""
    import threading

    from fiberdesign.batch import InFlight

    in_flight, stop = InFlight(), threading.Event()

    def churn():  # runs start and end as fast as the manager serves them
        i = 0
        while not stop.is_set():
            in_flight.status[f"run{i % 20}"] = (0.1, 1.0, 1, 0)
            in_flight.status.pop(f"run{(i + 10) % 20}", None)
            i += 1

    for i in range(20):  # never empty from here on: the churn keeps 10 runs in flight
        in_flight.status[f"run{i}"] = (0.1, 1.0, 1, 0)
    worker = threading.Thread(target=churn)
    worker.start()
    try:
        texts = [in_flight.text() for _ in range(300)]
    finally:
        stop.set()
        worker.join()
        in_flight.close()
    assert all(t.startswith("running ") for t in texts)


def test_each_job_runs_with_its_own_environment_in_one_pool(tmp_path, monkeypatch):
    """run_all's environments: a job's variables are its own (the hook's and the fix's runs side by side in one
    pool, benchmarks/cheapest_setting.py). A scaled inertia is refused on the hook before any engine starts, so
    the same scene fails on the hook and runs on the fix; the process's own variable is untouched."""
    import os

    monkeypatch.setenv("FIBERDESIGN_FORCES", "fix")
    scene = SHORT.replace(numerics__rotational_inertia=3.0)
    jobs = [(tmp_path / "hook", scene), (tmp_path / "fix", scene)]
    rows = run_all(jobs, workers=1, environments={tmp_path / "hook": {"FIBERDESIGN_FORCES": "hook"}})
    assert list(rows.outcome) == ["failed", "none"]
    assert "rotational_inertia" in rows.reason[0] and "FIBERDESIGN_FORCES=fix" in rows.reason[0]
    assert os.environ["FIBERDESIGN_FORCES"] == "fix"
    assert json.loads((tmp_path / "fix" / "result.json").read_text())["metadata"]["forces"] == "fix"
