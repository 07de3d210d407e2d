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
