"""Reference runs: one small run of each kind, kept so that a redesign is shown to change nothing.

Usage::

    python tests/reference_runs.py --write             # (re)write every reference from today's code
    python tests/reference_runs.py --write two_way     # only the named cases

A one-way run, a flocculation-zone run, a two-way coupled run (Table 4 scene, 20 ms of injection) and a
three-point bending calibration (one modulus, 5 spheres); the three runs with the Python hook (``one_way``,
...) and with the compiled fix (``one_way_fix``, ...). ``tests/integration/test_reference_runs.py`` runs
each again and requires the same ``series.csv`` byte for byte (and, for the calibration, the same deflection
to the last bit): the same scene and seed give the same trajectory on this machine's kind (one MPI rank, the
LAMMPS wheel the package pins). Rewrite the references only for a change that is meant to move the physics,
and say so in its commit: ``made_by.json`` records, for each case, the command, the version and the source
commit that wrote it.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

REFERENCES = Path(__file__).parent / "data" / "reference_runs"
# the run cases with the Python hook (written before the redesign of issue 22), the calibration, and the same
# runs with the compiled fix, the default path since issue 23 (written when it became the default)
CASES = ("one_way", "zone", "two_way", "calibration", "one_way_fix", "zone_fix", "two_way_fix")


def forces_of(name: str) -> str:
    """The force path of a case: the compiled fix for the ``_fix`` cases, else the Python hook."""
    return "fix" if name.endswith("_fix") else "hook"


def case_scene(name: str):
    """The scene of a run case (Table 4, 20 ms of injection: 9 fibers)."""
    from fiberdesign import Scene

    short = Scene().replace(operation__injection_time=0.02)
    name = name.removesuffix("_fix")
    if name == "one_way":
        return short
    if name == "zone":  # denser, so that the zone's pull gathers fibers while they pass
        return short.replace(operation__fiber_loading=30.0, operation__injection_mode="flocculation-zone",
                             numerics__timestep_safety=0.3)
    if name == "two_way":  # a re-solve at every check (tolerance 0), on the coarse coupled grid
        return short.replace(numerics__coupling="two-way", numerics__coupling_interval=1000,
                             numerics__coupling_tolerance=0.0)
    raise ValueError(f"no run case {name!r}")


def run_case(name: str, folder: Path) -> Path:
    """Run one case into ``folder``; returns the file compared (series.csv or bending.csv)."""
    if name == "calibration":
        from fiberdesign import Fiber
        from fiberdesign.calibration import calibrate_bending

        result = calibrate_bending(Fiber(), [3.7e6], spheres=(5,), folder=folder / "logs")
        table = result.table().drop(columns=[c for c in result.table().columns if "wall" in c])
        path = folder / "bending.csv"
        table.to_csv(path, index=False, float_format="%.17g")
        return path
    from fiberdesign.outcome import FIRST_RULE
    from fiberdesign.run import simulate

    import os

    flow = None
    scene = case_scene(name)
    if scene.numerics.coupling == "two-way":
        from fiberdesign import flowfield

        flow = flowfield.solve(scene.geometry, scene.fluid, scene.operation.mass_flow_rate, resolution=0.5)
    # the rule the references were written under, named: a run stops when it is decided, so a change of
    # the default rule (issue 21's) would change where the series ends, not the physics the test guards
    before = os.environ.get("FIBERDESIGN_FORCES")
    os.environ["FIBERDESIGN_FORCES"] = forces_of(name)
    try:
        result = simulate(scene, folder / "run", flow=flow, criteria=FIRST_RULE, plot=False)
    finally:
        if before is None:
            os.environ.pop("FIBERDESIGN_FORCES")
        else:
            os.environ["FIBERDESIGN_FORCES"] = before
    assert result.metadata["forces"] == forces_of(name)
    return folder / "run" / "series.csv"


def write_references(names=CASES) -> None:
    """Run the named cases and keep their files as the references; record who wrote each."""
    import subprocess
    import tempfile

    import fiberdesign
    from fiberdesign.plugin import powers_four_at_once

    REFERENCES.mkdir(parents=True, exist_ok=True)
    commit = subprocess.run(["git", "-C", str(REFERENCES), "rev-parse", "HEAD"], capture_output=True,
                            text=True).stdout.strip() or "unknown"
    record_path = REFERENCES / "made_by.json"
    record = json.loads(record_path.read_text()) if record_path.exists() else {}
    cases = record.get("cases", {})
    for name in names:
        with tempfile.TemporaryDirectory() as tmp:
            made = run_case(name, Path(tmp))
            (REFERENCES / f"{name}.csv").write_bytes(made.read_bytes())
        cases[name] = {"command": f"python tests/reference_runs.py --write {name}",
                       "fiberdesign_version": fiberdesign.__version__, "source_commit": commit}
        if forces_of(name) == "fix":  # a fix case repeats bit for bit only where the powers are taken alike
            cases[name]["powers_four_at_once"] = powers_four_at_once()
        print(f"wrote {REFERENCES / (name + '.csv')}")
    record_path.write_text(json.dumps({"cases": {n: cases[n] for n in CASES if n in cases}}, indent=2) + "\n")


if __name__ == "__main__":
    chosen = sys.argv[2:] or list(CASES)
    if sys.argv[1:2] != ["--write"] or not set(chosen) <= set(CASES):
        sys.exit(__doc__)
    write_references(chosen)
