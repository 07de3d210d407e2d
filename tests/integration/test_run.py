"""Bridging runs end to end: folder, result, determinism, outcome detection, CLI."""

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from fiberdesign import flowfield
from fiberdesign import InputError, Scene
from fiberdesign.cli import main
from fiberdesign.run import RunResult, simulate

pytestmark = pytest.mark.engine

SHORT = Scene().replace(operation__injection_time=0.02)  # Table 4, 9 fibers; the shipped flow field serves it


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FIBERDESIGN_CACHE", str(tmp_path / "cache"))


def test_short_run_folder_result_and_reload(tmp_path):
    import fiberdesign

    result = fiberdesign.simulate(SHORT, tmp_path / "run", early_stop=False)  # until every fiber has left
    folder = tmp_path / "run"
    for name in ("scene.toml", "result.json", "series.csv", "summary.png", "log.lammps"):
        assert (folder / name).is_file(), name
    assert not (tmp_path / ".run.partial").exists()
    assert result.outcome == "none" and result.time_to_bridge is None
    m = result.metadata
    assert m["fibers_injected"] == int(SHORT.fiber_injection_rate * 0.02)
    assert m["fibers_passed"] == m["fibers_injected"] and not m["stopped_early"]  # all left by the time limit
    assert m["timestep_s"] > 0 and m["atom_steps_per_s"] > 0 and m["criteria"]["plug_fibers"] == 3
    assert 0 < m["cpu_time_s"] <= m["wall_time_s"] * os.cpu_count() + 0.5  # every thread at most every core
    assert m["versions"]["lammps"].startswith("2025.") and m["fiberdesign_version"] == fiberdesign.__version__
    import re
    import subprocess

    head = subprocess.run(["git", "-C", str(Path(fiberdesign.__file__).parent), "rev-parse", "HEAD"],
                          capture_output=True, text=True).stdout.strip()
    source = m["versions"]["fiberdesign_source"]  # the code a label came from (a checkout here, as in CI)
    assert source == "unknown" if not head else re.fullmatch(head + r"(\+changes)?", source)
    back = RunResult.load(folder)
    assert back.outcome == result.outcome and back.scene == SHORT
    pd.testing.assert_frame_equal(back.series, result.series, check_dtype=False)
    with pytest.raises(InputError, match="run folder must be a folder written by fiberdesign run"):
        RunResult.load(tmp_path)


def test_same_scene_and_seed_give_the_same_run(tmp_path):
    a = simulate(SHORT, tmp_path / "a", plot=False)
    b = simulate(SHORT, tmp_path / "b", plot=False)
    pd.testing.assert_frame_equal(a.series, b.series)
    c = simulate(SHORT.replace(seed=7), tmp_path / "c", plot=False)
    assert not np.array_equal(a.series["front_x"].to_numpy(), c.series["front_x"].to_numpy())


def test_fibers_wider_than_the_hole_plug_it_permanently(tmp_path):
    """A 2.5 mm restriction at 0.1 kg/s: 1.5 cm fibers lodge in the taper and the plug holds."""
    scene = Scene().replace(geometry__restriction_diameter="2.5 mm", operation__mass_flow_rate=0.1,
                            operation__fiber_loading=40, operation__injection_time=0.6,
                            numerics__upstream_length=0.016)
    flow = flowfield.solve(scene.geometry, scene.fluid, 0.1, resolution=0.5)
    result = simulate(scene, tmp_path / "plug", flow=flow)
    assert result.outcome == "permanent"
    assert 0.05 < result.time_to_bridge < 0.5
    assert result.fibers_in_plug >= 3
    assert result.metadata["stopped_early"]
    assert result.metadata["fibers_passed"] < result.metadata["fibers_injected"] / 2


def test_cli_run_json(tmp_path, capsys):
    path = SHORT.to_toml(tmp_path / "scene.toml")
    assert main(["run", str(path), "--out", str(tmp_path / "cli"), "--json", "--dump", "--no-early-stop"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["outcome"] == "none" and summary["fibers_passed"] == summary["fibers_injected"]  # all left
    assert (tmp_path / "cli" / "result.json").is_file()
    dump = (tmp_path / "cli" / "fibers.dump").read_text()  # LAMMPS text dump, which OVITO reads
    assert dump.count("ITEM: TIMESTEP") == len(pd.read_csv(tmp_path / "cli" / "series.csv")) + 1
    assert "ITEM: ATOMS id mol x y z radius vx vy vz" in dump


def test_cli_run_rejects_bad_scene_before_the_engine(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[numerics]\nupstream_length = '1 mm'\n")
    assert main(["run", str(bad), "--out", str(tmp_path / "x")]) == 2
    assert "Numerics.upstream_length must be >= Fiber.length" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_two_ranks_give_the_same_counts_as_one(tmp_path, capfd):
    path = SHORT.to_toml(tmp_path / "scene.toml")
    one = simulate(SHORT, tmp_path / "one", plot=False)
    assert main(["run", str(path), "--out", str(tmp_path / "two"), "--np", "2", "--json"]) == 0
    summary = json.loads(capfd.readouterr().out)
    two = RunResult.load(tmp_path / "two")
    assert summary["outcome"] == one.outcome and two.metadata["ranks"] == 2
    counts = ["fibers_injected", "fibers_passed", "fibers_present", "fibers_in_zone", "fibers_held"]
    pd.testing.assert_frame_equal(one.series[counts], two.series[counts], check_dtype=False)


def test_flocs_enter_whole(tmp_path):
    scene = SHORT.replace(operation__injection_mode="flocs", operation__injection_time=0.05)
    result = simulate(scene, tmp_path / "flocs", plot=False)
    m = result.metadata
    assert m["injection_mode"] == "flocs" and m["floc_size"] >= 3
    assert m["fibers_injected"] >= m["floc_size"]
    first = result.series[result.series.fibers_injected > 0].iloc[0]
    assert first.fibers_injected >= 3 and first.largest_cluster >= 2  # a floc arrives as touching fibers


def test_flocculation_zone_gathers_dispersed_fibers_into_flocs(tmp_path):
    """Same fibers, same places (one seed): through the zone they touch in clusters; without it they do not."""
    scene = SHORT.replace(operation__fiber_loading=30.0, operation__injection_time=0.08, numerics__timestep_safety=0.3)
    zone = simulate(scene.replace(operation__injection_mode="flocculation-zone"), tmp_path / "zone", plot=False)
    dispersed = simulate(scene, tmp_path / "dispersed", plot=False)
    assert zone.metadata["flocculation_zone"]["radius_m"] == pytest.approx(0.0127)
    assert zone.metadata["fibers_injected"] == dispersed.metadata["fibers_injected"] >= 60
    # measured: largest cluster 2.04 on average (at most 5) against 1.33 (3) dispersed
    assert zone.series.largest_cluster.mean() >= 1.3 * dispersed.series.largest_cluster.mean()
    assert zone.series.largest_cluster.max() > dispersed.series.largest_cluster.max()


def test_flocculation_zone_is_refused_on_several_ranks_with_the_hook(tmp_path, monkeypatch):
    monkeypatch.setenv("PMI_SIZE", "2")
    monkeypatch.setenv("FIBERDESIGN_FORCES", "hook")
    with pytest.raises(InputError, match="Operation.injection_mode.*several MPI ranks"):
        simulate(SHORT.replace(operation__injection_mode="flocculation-zone"), tmp_path / "x", plot=False)
