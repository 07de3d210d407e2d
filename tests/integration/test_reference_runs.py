"""Behaviour unchanged: each kind of run gives its kept reference byte for byte (tests/reference_runs.py).

Reference: the series written by the code before the redesign of issue 22, with the Python hook, and the same
runs with the compiled fix, written when it became the default (issue 23) (``made_by.json`` names the
commit of each; the two-way case was written again once, when the coupling took the engine's drag law, whose
Reynolds number multiplies in another order: the series moved by 1e-11 relative from row 9). Tolerance: none
for the one-way, zone and calibration cases; the same scene and seed give the same ``series.csv`` (one rank,
the pinned LAMMPS). The two-way case re-solves the flow with FiPy at every exchange, which stops at a 1e-2
velocity change and so turns a round-off of 1e-15 in its input into 4e-10 in the pressure (measured): the
libraries' own round-off (numpy, scipy, fipy are not pinned) moves it. There its counts must be equal and every
other number within 1e-5 relative (a fresh environment of 2026-12-24 gave 4e-7 at most, in the largest bond
strain of the last row, the same counts throughout).

The fix takes the drag law's powers four at once where glibc's libmvec and an AVX2 CPU are there, else one by
one; the two differ in the last bit (the series by 3e-7 at most over 20 ms, measured), so a fix case repeats
its reference bit for bit where the machine does what the reference's did (``made_by.json``), and otherwise
within the two-way case's tolerance.

The fix's runs against the hook's (the same scenes and seeds, 20 ms): the same counts at every row, the
other numbers within 5e-7 relative (the two sum the same laws in another order, 1e-16, and a run amplifies
it), so each path keeps a reference of its own.
"""

import importlib.util
import io
import json
from pathlib import Path

import numpy as np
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
    from fiberdesign.plugin import powers_four_at_once

    made = reference_runs.run_case(case, tmp_path)
    reference = reference_runs.REFERENCES / f"{case}.csv"
    got, want = made.read_text().splitlines(), reference.read_text().splitlines()
    assert got[0] == want[0], f"{case}: columns changed"
    assert len(got) == len(want), f"{case}: {len(got) - 1} rows against the reference's {len(want) - 1}"
    written = json.loads((reference_runs.REFERENCES / "made_by.json").read_text())["cases"][case]
    other_powers = reference_runs.forces_of(case) == "fix" and \
        written.get("powers_four_at_once") != powers_four_at_once()
    if case.startswith("two_way") or other_powers:
        assert_counts_equal_and_numbers_close(made.read_text(), reference.read_text(), 1e-5)
        return
    first = next((i for i, (a, b) in enumerate(zip(got, want)) if a != b), None)
    assert first is None, f"{case}: row {first} differs:\n got  {got[first]}\n want {want[first]}"


def assert_counts_equal_and_numbers_close(got: str, want: str, tolerance: float) -> None:
    import pandas as pd

    got, want = pd.read_csv(io.StringIO(got)), pd.read_csv(io.StringIO(want))
    for column in want.columns:
        a, b = got[column], want[column]
        if b.dtype.kind in "iub" or b.dtype == object:
            assert a.astype(str).equals(b.astype(str)), f"{column} differs"
        else:
            scale = np.maximum(np.abs(b.to_numpy()), 1e-300)
            worst = np.nanmax(np.abs(a.to_numpy() - b.to_numpy()) / scale, initial=0.0)
            assert worst <= tolerance and np.array_equal(np.isnan(a), np.isnan(b)), f"{column}: {worst:.2g}"
