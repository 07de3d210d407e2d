"""Graded r-z grids for the pipe with a restriction (pure numpy).

Cells are fine where the flow is fast and its boundary layers thin: across the
throat radius, clustered towards the throat wall, and along the taper and the
throat; they grow towards the inlet, where the flow is slow and uniform. The
throat radius and the start of the taper and of the throat fall on faces.
"""

from __future__ import annotations

from dataclasses import dataclass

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

    q = brentq(total, 1 + 1e-12, 10.0) if last < uniform else brentq(total, 1e-3, 1 - 1e-12)
    sizes = last * q ** np.arange(n)[::-1]  # largest at a
    faces = a + np.concatenate([[0.0], np.cumsum(sizes)])
    faces[-1] = b
    return faces


@dataclass(frozen=True)
class GridSpec:
    """Cell counts of the graded grid; ``refine(k)`` multiplies each by k."""

    throat_radial: int = 12  # cells from the axis to the throat wall
    outer_radial: int = 12  # cells from the throat radius to the pipe wall
    upstream: int = 15  # cells along the straight pipe (slow, uniform flow: few suffice)
    taper: int = 60  # cells along the taper (the pressure drop converges with these)
    throat: int = 40  # cells along the throat
    wall_fraction: float = 0.25  # size of the cell at a wall relative to the uniform size

    def refine(self, k: float) -> "GridSpec":
        """Every cell count times k (rounded), the grading kept."""
        def n(count):
            return max(1, int(round(count * k)))
        return GridSpec(n(self.throat_radial), n(self.outer_radial), n(self.upstream), n(self.taper),
                        n(self.throat), self.wall_fraction)

    @property
    def cells(self) -> int:
        return (self.throat_radial + self.outer_radial) * (self.upstream + self.taper + self.throat)


def graded_faces(geometry, spec: GridSpec) -> tuple[np.ndarray, np.ndarray]:
    """(r_faces, z_faces) of the graded grid for a :class:`fiberdesign.Geometry`, m."""
    R, r = geometry.pipe_diameter / 2, geometry.restriction_diameter / 2
    w = spec.wall_fraction
    r_inner = stretched(0.0, r, spec.throat_radial, w * r / spec.throat_radial)
    outer_uniform = (R - r) / spec.outer_radial
    # from the throat radius outwards: cells grow from the throat wall, then cluster at the pipe wall
    half = max(1, spec.outer_radial // 2)
    mid = r + (R - r) / 2
    rise = r + mid - stretched(r, mid, half, w * outer_uniform)[::-1]  # mirrored: finest at r
    fall = stretched(mid, R, spec.outer_radial - half, w * outer_uniform)
    r_faces = np.concatenate([r_inner, rise[1:], fall[1:]])
    taper_dz = geometry.taper_length / spec.taper
    z_up = stretched(0.0, geometry.taper_start, spec.upstream, taper_dz)
    z_taper = np.linspace(geometry.taper_start, geometry.throat_start, spec.taper + 1)
    z_throat = np.linspace(geometry.throat_start, geometry.length, spec.throat + 1)
    z_faces = np.concatenate([z_up, z_taper[1:], z_throat[1:]])
    return r_faces, z_faces
