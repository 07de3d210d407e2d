"""The stability guard's checks, on diagnostics from a stand-in engine."""

import math

import pytest

from fiberdesign.errors import SimulationUnstable
from fiberdesign.stability import StabilityGuard


class FakeEngine:
    system = None
    log_path = "log.lammps"

    def __init__(self, **diag):
        self._diag = {"step": 500, "atoms": 10, "kinetic_energy": 1e-9, "rotational_energy": 1e-10,
                      "max_speed": 0.1, **diag}

    def diagnostics(self):
        return self._diag


def test_healthy_state_passes():
    StabilityGuard(max_speed=1.0, energy_ceiling=1e-6)(FakeEngine())


@pytest.mark.parametrize("diag, cause", [
    ({"kinetic_energy": math.nan}, "non-finite"),
    ({"max_speed": math.inf}, "non-finite"),
    ({"max_speed": 50.0}, "runaway velocity"),
    ({"kinetic_energy": 1e-3}, "energy grew with no source"),
])
def test_each_failure_is_named(diag, cause):
    with pytest.raises(SimulationUnstable) as info:
        StabilityGuard(max_speed=1.0, energy_ceiling=1e-6)(FakeEngine(**diag))
    assert cause in info.value.cause and info.value.step == 500
    assert "time step" in info.value.remedy
