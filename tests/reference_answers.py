"""The shipped model's answers at fixed points, kept so that a change of code is shown to leave them alone.

Usage::

    python tests/reference_answers.py --write     # (re)write tests/data/reference_answers.csv

P(bridge) and its 95 % interval from the shipped model itself (``load_model``) and from its fast table,
at 256 Sobol points of the training box, the Table 4 point and 8 points beyond the box (the model
extrapolates there; the table refuses). ``tests/unit/test_reference_answers.py`` requires the same answers
to 1e-12. Rewrite the file only in the commit that retrains the shipped model (``make model``), and say so:
``reference_answers.json`` records the command, the version and the model file's SHA-256.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

REFERENCE = Path(__file__).parent / "data" / "reference_answers.csv"


def points(model) -> dict[str, np.ndarray]:
    """The design points (SI), one array per variable the model varies."""
    from scipy.stats import qmc

    from fiberdesign.surrogate.variables import VARIABLES

    names = list(model.ranges)
    unit = np.vstack([qmc.Sobol(len(names), seed=2212).random(256),
                      np.full((1, len(names)), np.nan),  # the base scene's values (Table 4)
                      qmc.Sobol(len(names), seed=2213).random(8) * 1.6 - 0.3])  # some beyond the box
    out = {}
    for j, name in enumerate(names):
        low, high = model.ranges[name]
        base = VARIABLES[name].of(model.base)
        column = unit[:, j]
        out[name] = np.where(np.isnan(column), base, VARIABLES[name].from_unit(low, high, np.nan_to_num(column)))
    # a cohesion below 0 is no design: beyond-the-box points keep it at the range's ends
    if "cohesion" in out:
        out["cohesion"] = np.clip(out["cohesion"], *model.ranges["cohesion"])
    return out


def answers():
    """A DataFrame: the points, the model's P and interval, the fast table's (NaN where it refuses)."""
    import pandas as pd

    from fiberdesign.surrogate.model import default_model_path, load_model
    from fiberdesign.surrogate.table import file_sha256, load_table, table_path

    path = default_model_path()
    model = load_model(path)
    table = load_table(table_path(path), file_sha256(path))
    values = points(model)
    frame = pd.DataFrame(values)
    frame["p"] = model.probability(values)
    frame["low"], frame["high"] = model.band(values)
    inside = np.array([not table.outside({k: v[i:i + 1] for k, v in values.items()}) for i in range(len(frame))])
    frame["table_p"] = frame["table_low"] = frame["table_high"] = np.nan
    if inside.any():
        chosen = {k: v[inside] for k, v in values.items()}
        frame.loc[inside, "table_p"] = table.probability(chosen)
        low, high = table.band(chosen)
        frame.loc[inside, "table_low"], frame.loc[inside, "table_high"] = low, high
    return frame, file_sha256(path)


def write() -> None:
    import fiberdesign

    frame, sha = answers()
    REFERENCE.parent.mkdir(parents=True, exist_ok=True)
    frame.to_csv(REFERENCE, index=False, float_format="%.17g")
    REFERENCE.with_suffix(".json").write_text(json.dumps({
        "command": "python tests/reference_answers.py --write", "fiberdesign_version": fiberdesign.__version__,
        "model_sha256": sha, "points": len(frame)}, indent=2) + "\n")
    print(f"wrote {REFERENCE} ({len(frame)} points)")


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit(__doc__)
    write()
