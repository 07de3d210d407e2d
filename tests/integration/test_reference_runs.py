"""Behaviour unchanged: each kind of run gives its kept reference byte for byte (tests/reference_runs.py).

Reference: the series written by the code before the redesign of issue 22 (``made_by.json`` names the
commit of each; the two-way case was written again once, when the coupling took the engine's drag law, whose
Reynolds number multiplies in another order: the series moved by 1e-11 relative from row 9). Tolerance: none; the same scene and seed give the same ``series.csv`` (one rank, the pinned LAMMPS).
"""

import importlib.util
from pathlib import Path

import pytest

pytestmark = pytest.mark.engine

_spec = importlib.util.spec_from_file_location("reference_runs", Path(__file__).parents[1] / "reference_runs.py")
reference_runs = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(reference_runs)


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FIBERDESIGN_CACHE", str(tmp_path / "cache"))


@pytest.mark.parametrize("case", reference_runs.CASES)
def test_a_run_repeats_its_reference_exactly(case, tmp_path):
    made = reference_runs.run_case(case, tmp_path)
    reference = reference_runs.REFERENCES / f"{case}.csv"
    got, want = made.read_text().splitlines(), reference.read_text().splitlines()
    assert got[0] == want[0], f"{case}: columns changed"
    assert len(got) == len(want), f"{case}: {len(got) - 1} rows against the reference's {len(want) - 1}"
    first = next((i for i, (a, b) in enumerate(zip(got, want)) if a != b), None)
    assert first is None, f"{case}: row {first} differs:\n got  {got[first]}\n want {want[first]}"
