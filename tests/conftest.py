"""Shared fixtures. Tests in tests/integration start tiny LAMMPS jobs."""

import warnings

import pytest

from fiberdesign.scene import FiberModelWarning


@pytest.fixture(autouse=True)
def _coarse_fibers_are_deliberate():
    """Tests build coarse fibers on purpose; the warning is tested on its own."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FiberModelWarning)
        yield


@pytest.fixture(scope="session")
def save_synthetic_run():
    """A function that writes a finished run folder of ``scene`` with ``outcome`` and no engine (a plug at
    0.1 s when it is permanent, 100 fibers injected, labelled by today's outcome rule): the training data of
    tests whose bridging follows a known rule."""
    import pandas as pd

    from fiberdesign.outcome import OutcomeCriteria
    from fiberdesign.run import RunResult

    def save(folder, scene, outcome: str) -> None:
        meta = {"fibers_injected": 100, "wall_time_s": 1.0, "simulated_time_s": 0.5, "timestep_s": 1e-7,
                "fiberdesign_version": "test", "criteria": OutcomeCriteria().as_dict()}
        RunResult(outcome, 0.1 if outcome == "permanent" else None, 5, pd.DataFrame(), scene, meta).save(folder)

    return save
