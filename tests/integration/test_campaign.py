"""Campaigns: `fiberdesign sample` runs a plan, resumes, survives SIGKILL, and runs on a Dask cluster."""

import json
import os
import random
import signal
import subprocess
import sys
import time

import pytest

from fiberdesign import Scene
from fiberdesign.surrogate.campaign import run_campaign
from fiberdesign.surrogate.dataset import build_dataset, run_folders
from fiberdesign.surrogate.plan import SamplingPlan

pytestmark = pytest.mark.engine

# Table 4 at its own rate and viscosity (the shipped flow field serves every run), 0.02 s of injection
PLAN = """
[plan]
base = "base.toml"
points = {points}
method = "sobol"
sampler_seed = 5
fixed_pumped_mass = false

[variables.loading]
low = "5 g/L"
high = "30 g/L"
[variables.stiffness]
low = "2 MPa"
high = "8 MPa"
[variables.rate]
low = "1 kg/s"
high = "1 kg/s"
[variables.viscosity]
low = "60 cP"
high = "60 cP"
"""


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FIBERDESIGN_CACHE", str(tmp_path / "cache"))


def _plan(tmp_path, points):
    Scene().replace(operation__injection_time=0.02).to_toml(tmp_path / "base.toml")
    (tmp_path / "plan.toml").write_text(PLAN.format(points=points))
    return tmp_path / "plan.toml"


def _cli(*args):
    return [sys.executable, "-m", "fiberdesign", *args]


def test_campaign_killed_at_a_random_moment_loses_nothing_finished(tmp_path):
    plan = _plan(tmp_path, 6)
    out = tmp_path / "campaign"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    proc = subprocess.Popen(_cli("sample", str(plan), "--out", str(out), "--workers", "2"), env=env,
                            start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and len(list((out / "runs").glob("*/result.json"))) < 2:
        time.sleep(0.2)
    time.sleep(random.Random(os.getpid()).uniform(0.0, 3.0))  # a random moment, runs in flight
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = {p.parent.name: p.stat().st_mtime_ns for p in (out / "runs").glob("*/result.json")}
    assert len(before) >= 2
    for folder in run_folders([out]):  # what was left is either a whole run or nothing
        record = json.loads((folder / "result.json").read_text())
        assert record["outcome"] in ("none", "temporary", "permanent")
    done = subprocess.run(_cli("sample", str(plan), "--out", str(out), "--json"), env=env, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["runs"] == 6 and "not run" not in summary["outcomes"] and "failed" not in summary["outcomes"]
    after = {p.parent.name: p.stat().st_mtime_ns for p in (out / "runs").glob("*/result.json")}
    assert len(after) == 6 and all(after[k] == v for k, v in before.items())  # finished runs kept, not rerun
    table = build_dataset([out])
    assert len(table) == 6 and table.run.is_unique  # no duplicate, no partial folder read as a run
    assert set(json.loads((out / "campaign.json").read_text())["batches"][0]["runs"]) == set(after)


def test_campaign_on_a_dask_cluster(tmp_path):
    from distributed import LocalCluster

    plan = SamplingPlan.from_toml(_plan(tmp_path, 2))
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        folders = run_campaign(plan, tmp_path / "campaign", scheduler=cluster.scheduler_address, progress=False)
    assert len(folders) == 2 and all((f / "result.json").is_file() for f in folders)
    assert set(build_dataset([tmp_path / "campaign"]).outcome) <= {"none", "temporary", "permanent"}
