"""Stability guard: stop an unstable run within the chunk where it happened.

After every chunk the guard reads global diagnostics (correct on N ranks)
and raises :class:`~fiberdesign.errors.SimulationUnstable` with the step, the
cause and a remedy when:

* the kinetic or rotational energy, or the fastest speed, is not finite;
* a sphere moves faster than ``max_speed`` (runaway: faster than anything the
  flow or the initial state can explain);
* kinetic plus rotational energy exceeds ``energy_ceiling`` (energy growing
  with no source, for runs without external forcing);
* a bond broke: its strain passed ``Numerics.bond_strain_limit`` (the bond's
  critical values, see ``lammps_inputs/fiber_bonds.lmp``).

Lost atoms are caught by LAMMPS itself (``thermo_modify lost error``) at the
end of the chunk and translated by the engine, which names a broken bond as
the cause when one is missing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .errors import SimulationUnstable


REDUCE_STEP = "reduce the time step (Numerics.timestep_safety)"
TORN_FIBER = REDUCE_STEP + ", or check forces that could tear a fiber"


def broken_bonds_error(step: int, broken: int, hint: str, log_path, detail: str = "") -> SimulationUnstable:
    """The error for ``broken`` bonds that passed the bond-strain limit."""
    cause = f"{broken} bond(s) strained beyond Numerics.bond_strain_limit broke" + (f" ({detail})" if detail else "")
    return SimulationUnstable(step, cause, TORN_FIBER + hint, str(log_path))


@dataclass
class StabilityGuard:
    """Checks run after each chunk.

    Parameters
    ----------
    max_speed : float
        Largest credible sphere speed, m/s.
    energy_ceiling : float, optional
        Largest credible kinetic + rotational energy, J (None: no check).
    """

    max_speed: float
    energy_ceiling: float | None = None

    def __call__(self, engine) -> None:
        d = engine.diagnostics()
        system = engine.system

        def hint() -> str:  # written out only for a failure: a run checks every chunk
            return "" if system is None else "; " + system.describe_timestep()

        def unstable(cause: str) -> SimulationUnstable:
            return SimulationUnstable(d["step"], cause, REDUCE_STEP + hint(), str(engine.log_path))

        energy = d["kinetic_energy"] + d["rotational_energy"]
        if not all(math.isfinite(v) for v in (energy, d["max_speed"])):
            raise unstable("non-finite velocities or energies (NaN or inf)")
        if d["max_speed"] > self.max_speed:
            raise unstable(f"runaway velocity: a sphere moves at {d['max_speed']:.3g} m/s, "
                           f"above the credible {self.max_speed:.3g} m/s")
        broken = 0 if system is None else system.broken_bonds(d["bonds"])
        if broken:
            raise broken_bonds_error(d["step"], broken, hint(), engine.log_path)
        if self.energy_ceiling is not None and energy > self.energy_ceiling:
            raise unstable(f"energy grew with no source: kinetic + rotational {energy:.3g} J "
                           f"exceeds {self.energy_ceiling:.3g} J")
