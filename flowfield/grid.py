"""Body-fitted r-z grids for the pipe with a restriction (pure numpy).

The grid is structured in (xi, z), xi = r / R(z) the fraction of the local
wall radius, so the taper and the throat walls are cell faces. Cells cluster
towards the wall, where the boundary layers are thin, and are fine along the
taper and the throat; they grow towards the inlet, where the flow is slow and
uniform. The start of the taper and of the throat fall on faces.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.optimize import brentq


def stretched(a: float, b: float, n: int, last: float) -> np.ndarray:
    """n + 1 faces from a to b whose cells grow geometrically, the cell at b of size ``last``.

    Uniform when ``last`` is (b - a) / n; ``last`` smaller than that clusters at b.
    """
    span = b - a
    if n < 1:
        raise ValueError("need at least one cell")
    uniform = span / n
    if np.isclose(last, uniform, rtol=1e-9) or n == 1:
        return np.linspace(a, b, n + 1)

    def total(q):  # cells last, last q, last q^2, ... sum to span
        return last * (q**n - 1) / (q - 1) - span

    # the growth ratio q of the cells: last q^(n-1) <= span bounds it by (span / last)^(1/(n-1))
    if last < uniform:
        q = brentq(total, 1 + 1e-12, (span / last) ** (1 / (n - 1)) * (1 + 1e-9))
    else:
        q = brentq(total, 1e-6, 1 - 1e-12)
    sizes = last * q ** np.arange(n)[::-1]  # largest at a
    faces = a + np.concatenate([[0.0], np.cumsum(sizes)])
    faces[-1] = b
    return faces


@dataclass(frozen=True)
class GridSpec:
    """Cell counts of the grid; ``refine(k)`` multiplies each by k."""

    radial: int = 24  # cells from the axis to the wall, at every z
    upstream: int = 15  # cells along the straight pipe (slow, uniform flow: few suffice)
    taper: int = 60  # cells along the taper
    throat: int = 40  # cells along the throat
    wall_fraction: float = 0.25  # size of the cell at the wall relative to the uniform size

    def refine(self, k: float) -> "GridSpec":
        """Every cell count times k (rounded), the grading kept."""
        def n(count):
            return max(1, int(round(count * k)))
        return GridSpec(n(self.radial), n(self.upstream), n(self.taper), n(self.throat), self.wall_fraction)

    @property
    def cells(self) -> int:
        return self.radial * (self.upstream + self.taper + self.throat)

    def as_dict(self) -> dict:
        return asdict(self)


def grid_faces(geometry, spec: GridSpec) -> tuple[np.ndarray, np.ndarray]:
    """(xi_faces, z_faces) for a :class:`fiberdesign.Geometry`: xi in [0, 1], z in m."""
    xi = stretched(0.0, 1.0, spec.radial, spec.wall_fraction / spec.radial)
    taper_dz = geometry.taper_length / spec.taper
    z_up = stretched(0.0, geometry.taper_start, spec.upstream, taper_dz)
    z_taper = np.linspace(geometry.taper_start, geometry.throat_start, spec.taper + 1)
    z_throat = np.linspace(geometry.throat_start, geometry.length, spec.throat + 1)
    return xi, np.concatenate([z_up, z_taper[1:], z_throat[1:]])
