"""Compiled point sampling of a tabulated axisymmetric field (numba).

One pass per point: locate the (z, xi) interval in O(1), interpolate the five
tabulated fields (u_r, u_z, dp/dr, dp/dz, omega_theta) bilinearly, rotate them
to Cartesian components. Fused in one compiled loop because the numpy
version (a gather per corner and field, and temporaries of size N) cost
0.7-0.9 ms per 10⁴ points, a quarter of a LAMMPS step of that many spheres.
"""

from __future__ import annotations

import math

from typing import NamedTuple

import numpy as np
from numba import njit


class FieldTables(NamedTuple):
    """What :func:`sample` reads of a tabulated field (``FlowField.sampling_tables()``), for compiled callers."""

    nodes: np.ndarray  # (nz + 2, nr + 2, 5) the tabulated fields on the node grid
    z_lut: tuple  # (lo, scale, table, upper, left, inverse_width, last) of the z axis
    xi_lut: tuple  # the same of the xi axis
    wall: np.ndarray  # (nz + 2,) wall radius at the z nodes
    dwall: np.ndarray  # its increment to the next node
    z_first: float
    z_last: float


@njit(cache=True, inline="always", error_model="numpy", fastmath=True)
def _locate(x, lo, scale, table, upper, left, inverse_width, last):
    """Interval index i and fraction t in [0, 1] of x on sorted nodes (see :func:`lookup_table`)."""
    b = (x - lo) * scale
    if b < 0.0:
        b = 0.0
    top = table.size - 1
    if b > top:
        b = top
    i = table[int(b)]
    if x > upper[i] and i < last:
        i += 1
    t = (x - left[i]) * inverse_width[i]
    if t < 0.0:
        t = 0.0
    elif t > 1.0:
        t = 1.0
    return i, t


@njit(cache=True, error_model="numpy", fastmath=True)
def sample(points, tables, u, grad_p, vorticity):
    """Fill u, grad_p, vorticity (N, 3) at Cartesian points (N, 3); zero outside the fluid. ``tables``: the
    field's :class:`FieldTables` as a plain tuple (``tuple(FieldTables(...))``; numba reads an exact tuple's
    types at a call from Python far faster than a NamedTuple's)."""
    nodes, z_lut, xi_lut, wall, dwall, z_first, z_last = tables
    zlo, zscale, ztable, zupper, zleft, zinv, zlast = z_lut
    xlo, xscale, xtable, xupper, xleft, xinv, xlast = xi_lut
    for n in range(points.shape[0]):
        x = points[n, 0]
        y = points[n, 1]
        zc = points[n, 2]
        r = np.sqrt(y * y + zc * zc)
        i, tz = _locate(x, zlo, zscale, ztable, zupper, zleft, zinv, zlast)
        radius = wall[i] + tz * dwall[i]
        if r > radius or x < z_first or x > z_last:
            for k in range(3):
                u[n, k] = 0.0
                grad_p[n, k] = 0.0
                vorticity[n, k] = 0.0
            continue
        j, tr = _locate(r / radius, xlo, xscale, xtable, xupper, xleft, xinv, xlast)
        w00 = (1.0 - tz) * (1.0 - tr)
        w01 = (1.0 - tz) * tr
        w10 = tz * (1.0 - tr)
        w11 = tz * tr
        a, b, c, d = nodes[i, j], nodes[i, j + 1], nodes[i + 1, j], nodes[i + 1, j + 1]
        ur = w00 * a[0] + w01 * b[0] + w10 * c[0] + w11 * d[0]
        uz = w00 * a[1] + w01 * b[1] + w10 * c[1] + w11 * d[1]
        dpdr = w00 * a[2] + w01 * b[2] + w10 * c[2] + w11 * d[2]
        dpdz = w00 * a[3] + w01 * b[3] + w10 * c[3] + w11 * d[3]
        omega = w00 * a[4] + w01 * b[4] + w10 * c[4] + w11 * d[4]
        inverse = 1.0 / r if r > 0.0 else 0.0
        cy = y * inverse
        cz = zc * inverse
        u[n, 0] = uz
        u[n, 1] = ur * cy
        u[n, 2] = ur * cz
        grad_p[n, 0] = dpdz
        grad_p[n, 1] = dpdr * cy
        grad_p[n, 2] = dpdr * cz
        vorticity[n, 0] = 0.0
        vorticity[n, 1] = -omega * cz
        vorticity[n, 2] = omega * cy


def lookup_table(nodes: np.ndarray) -> tuple:
    """The O(1) interval lookup of sorted non-uniform ``nodes``, in the order :func:`sample` takes it.

    A uniform table with bins no wider than the narrowest interval maps a
    coordinate to the interval where its bin starts; one comparison in
    :func:`_locate` fixes a bin that straddles a node. Points beyond the ends
    clamp to the end intervals. Returns (lo, scale, table, upper, left,
    inverse_width, last).
    """
    nodes = np.asarray(nodes, dtype=float)
    lo = float(nodes[0])
    span = float(nodes[-1] - nodes[0])
    bins = int(min(2_000_000, math.ceil(span / np.diff(nodes).min()) + 1))
    scale = bins / span
    starts = lo + np.arange(bins + 1) / scale
    table = np.clip(np.searchsorted(nodes, starts, side="right") - 1, 0, nodes.size - 2).astype(np.int64)
    return lo, scale, table, nodes[1:].copy(), nodes[:-1].copy(), 1.0 / np.diff(nodes), nodes.size - 2


@njit(cache=True, error_model="numpy", fastmath=True)
def sample_scalar(points, tables, nodes, outside, out):
    """Fill out (N,) with a tabulated scalar ``nodes`` (nz + 2, nr + 2) at Cartesian points (N, 3), bilinear
    in (z, xi) on the grid of ``tables`` (a plain :class:`FieldTables`) as :func:`sample`; ``outside`` beyond
    the fluid."""
    _, z_lut, xi_lut, wall, dwall, z_first, z_last = tables
    zlo, zscale, ztable, zupper, zleft, zinv, zlast = z_lut
    xlo, xscale, xtable, xupper, xleft, xinv, xlast = xi_lut
    for n in range(points.shape[0]):
        x = points[n, 0]
        r = np.sqrt(points[n, 1] * points[n, 1] + points[n, 2] * points[n, 2])
        i, tz = _locate(x, zlo, zscale, ztable, zupper, zleft, zinv, zlast)
        radius = wall[i] + tz * dwall[i]
        if r > radius or x < z_first or x > z_last:
            out[n] = outside
            continue
        j, tr = _locate(r / radius, xlo, xscale, xtable, xupper, xleft, xinv, xlast)
        out[n] = ((1.0 - tz) * ((1.0 - tr) * nodes[i, j] + tr * nodes[i, j + 1])
                  + tz * ((1.0 - tr) * nodes[i + 1, j] + tr * nodes[i + 1, j + 1]))
