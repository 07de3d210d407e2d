"""The shipped model answers as it did (tests/reference_answers.py): P and its interval, exact and fast.

Reference: the answers written when the shipped model was trained (``reference_answers.json`` names the
model file's SHA-256). Tolerance 1e-12 (a change of code that moves an answer further changes the model).
"""

import importlib.util
from pathlib import Path

import numpy as np
import pandas as pd

_spec = importlib.util.spec_from_file_location("reference_answers", Path(__file__).parents[1] / "reference_answers.py")
reference_answers = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(reference_answers)


def test_the_shipped_model_gives_its_reference_answers():
    got, _ = reference_answers.answers()
    want = pd.read_csv(reference_answers.REFERENCE)
    assert list(got.columns) == list(want.columns) and len(got) == len(want)
    for column in want.columns:
        a, b = got[column].to_numpy(float), want[column].to_numpy(float)
        assert np.array_equal(np.isnan(a), np.isnan(b)), column
        gap = np.nanmax(np.abs(a - b)) if np.isfinite(b).any() else 0.0
        assert gap <= 1e-12, f"{column}: answers moved by {gap:.3g}"
    assert np.isnan(want.table_p).sum() >= 1 and np.isfinite(want.table_p).sum() >= 257  # both paths checked
