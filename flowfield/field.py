"""FlowField: a solved axisymmetric flow, evaluated at Cartesian points.

The pipe axis is the Cartesian x axis; a point (x, y, z) has radius
r = sqrt(y² + z²) and axial position x. Axisymmetric fields map to 3D as

    u = (u_z, u_r y/r, u_r z/r),   grad p = (dp/dz, dp/dr y/r, dp/dr z/r),
    omega = omega_theta (0, -z/r, y/r),   omega_theta = du_r/dz - du_z/dr,

where (u_r, u_z) are the solver's radial and axial components (its z is the
pipe axis). The fields live on a grid structured in (z, xi), xi = r / R(z)
the fraction of the local wall radius; values are bilinear in (z, xi) between
cell centres, completed by the boundary values (axis: symmetry; wall: no
slip). Derivatives at fixed r follow from the chain rule,
d/dr = (1/R) d/dxi and d/dz|_r = d/dz|_xi - xi (R'/R) d/dxi. Outside the fluid
(beyond the wall, upstream of the inlet, downstream of the outlet) every field
is zero.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .sampling import FieldTables, lookup_table, sample, sample_scalar

FORMAT_VERSION = 2


@dataclass
class FlowField:
    """Velocity and pressure of the fluid in the pipe, SI units.

    Attributes
    ----------
    xi, z : (nr,), (nz,) cell centres: fraction of the wall radius, and m along the axis
    xi_faces, z_faces : cell faces
    ur, uz, p : (nz, nr) radial and axial velocity (m/s), pressure (Pa, 0 at the outlet)
    wall : (nz,) wall radius R at each z centre, m
    metadata : dict
        Inputs (geometry, fluid, rate), solver (iterations, residuals, wall
        time, resolution, version), Reynolds numbers, scaling.
    """

    xi: np.ndarray
    z: np.ndarray
    xi_faces: np.ndarray
    z_faces: np.ndarray
    ur: np.ndarray
    uz: np.ndarray
    p: np.ndarray
    wall: np.ndarray
    metadata: dict = field(default_factory=dict)
    factorization: object = field(default=None, repr=False, compare=False)  # in-memory LU (warm starts)

    def __post_init__(self):
        self._build_tables()

    # ----------------------------------------------------------- tables
    def _build_tables(self) -> None:
        """Node grids (cell centres plus boundary nodes) and the fields on them."""
        L = float(self.z_faces[-1])
        self._xn = np.concatenate([[0.0], self.xi, [1.0]])
        self._zn = np.concatenate([[0.0], self.z, [L]])
        ur = _pad(self.ur, axis_value=0.0, wall_value=0.0)
        uz = _pad(self.uz, axis_value=None, wall_value=0.0)
        p = _pad(self.p, axis_value=None, wall_value=None)
        R = np.concatenate([[self.wall[0]], self.wall, [self.wall[-1]]])
        dR = np.gradient(R, self._zn)
        xi = self._xn[None, :]
        scale = (xi * (dR / R)[:, None])  # xi R'/R
        def d_dr(f):
            return np.gradient(f, self._xn, axis=1) / R[:, None]

        def d_dz(f):
            return np.gradient(f, self._zn, axis=0) - scale * np.gradient(f, self._xn, axis=1)

        self._nodes = np.ascontiguousarray(np.stack([ur, uz, d_dr(p), d_dz(p), d_dz(ur) - d_dr(uz)], axis=-1))
        self._wall_z = R
        self._dwall_z = np.append(np.diff(R), 0.0)
        self._lut_z = lookup_table(self._zn)
        self._lut_x = lookup_table(self._xn)
        self._tables = tuple(FieldTables(self._nodes, self._lut_z, self._lut_x, self._wall_z, self._dwall_z,
                                         float(self._zn[0]), float(self._zn[-1])))

    def sampling_tables(self) -> tuple:
        """The field's :class:`~fiberdesign.flowfield.sampling.FieldTables` as a plain tuple, what
        :func:`~fiberdesign.flowfield.sampling.sample` reads (for compiled callers; made once)."""
        return self._tables

    # -------------------------------------------------------- evaluation
    def velocity(self, points) -> np.ndarray:
        """Fluid velocity (N, 3), m/s, at Cartesian points (N, 3), m."""
        return self.evaluate(points)[0]

    def pressure_gradient(self, points) -> np.ndarray:
        """grad p (N, 3), Pa/m."""
        return self.evaluate(points)[1]

    def vorticity(self, points) -> np.ndarray:
        """curl u (N, 3), 1/s: omega_theta times the azimuthal unit vector (0, -z/r, y/r)."""
        return self.evaluate(points)[2]

    def evaluate(self, points):
        """(velocity, pressure gradient, vorticity), each (N, 3), at Cartesian points (N, 3), m.

        Bilinear in (z, xi) between the nodes, one compiled pass (``sampling.sample``).
        """
        pts = np.ascontiguousarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"points must be an (N, 3) array, got shape {pts.shape}")
        u, g, w = np.empty(pts.shape), np.empty(pts.shape), np.empty(pts.shape)
        sample(pts, self.sampling_tables(), u, g, w)
        return u, g, w

    def cell_values(self, values, outside: float = 0.0) -> "CellValues":
        """A cell field (nz, nr) of this grid (a solid fraction, say) to evaluate at points as the flow is."""
        return CellValues(self, values, outside)

    @property
    def pressure_drop(self) -> float:
        """Inlet minus outlet pressure, Pa: area-weighted over the first cell row."""
        weights = self.xi * np.diff(self.xi_faces)
        return float(np.sum(self.p[0] * weights) / np.sum(weights))

    @property
    def reynolds(self) -> dict[str, float]:
        return {k: self.metadata[k] for k in ("reynolds_pipe", "reynolds_throat") if k in self.metadata}

    # ---------------------------------------------------------- storage
    def save(self, path: str | Path) -> Path:
        """Write one ``.npz`` (arrays and JSON metadata), atomically."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = dict(self.metadata, format_version=FORMAT_VERSION)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp.npz")
        os.close(fd)
        try:
            np.savez_compressed(tmp, xi=self.xi, z=self.z, xi_faces=self.xi_faces, z_faces=self.z_faces,
                                ur=self.ur, uz=self.uz, p=self.p, wall=self.wall,
                                metadata=np.array(json.dumps(meta)))
            os.chmod(tmp, 0o644)  # mkstemp makes files private; a field is data to share
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        return path

    @classmethod
    def load(cls, path: str | Path) -> "FlowField":
        """Read a field written by :meth:`save`; refuse other files with a clear error."""
        from fiberdesign.errors import InputError

        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                meta = json.loads(str(data["metadata"]))
                arrays = {k: data[k] for k in ("xi", "z", "xi_faces", "z_faces", "ur", "uz", "p", "wall")}
        except FileNotFoundError:
            raise InputError("flow field file", "an existing file", str(path)) from None
        except Exception as err:
            raise InputError("flow field file", "a FlowField .npz written by fiberdesign", str(path),
                             hint=str(err)) from None
        if meta.get("format_version") != FORMAT_VERSION:
            raise InputError("flow field file", f"format version {FORMAT_VERSION}", meta.get("format_version"))
        return cls(metadata=meta, **arrays)

    def scaled(self, rate_factor: float, viscosity_factor: float, metadata: dict) -> "FlowField":
        """Stokes scaling: velocity times the rate factor, pressure times viscosity x rate factors."""
        return FlowField(xi=self.xi, z=self.z, xi_faces=self.xi_faces, z_faces=self.z_faces,
                         ur=self.ur * rate_factor, uz=self.uz * rate_factor,
                         p=self.p * rate_factor * viscosity_factor, wall=self.wall, metadata=metadata)


def _pad(a: np.ndarray, axis_value, wall_value) -> np.ndarray:
    """Add boundary nodes: axis (r = 0), wall (r = R), inlet and outlet rows (copies)."""
    left = np.zeros((a.shape[0], 1)) + (a[:, :1] if axis_value is None else axis_value)
    right = np.zeros((a.shape[0], 1)) + (a[:, -1:] if wall_value is None else wall_value)
    a = np.concatenate([left, a, right], axis=1)
    return np.concatenate([a[:1], a, a[-1:]], axis=0)


class CellValues:
    """A scalar on a field's cells, bilinear in (z, xi) at points like the flow itself (boundary nodes
    copy the nearest cells); ``outside`` beyond the fluid."""

    def __init__(self, field: FlowField, values, outside: float = 0.0):
        values = np.asarray(values, dtype=float)
        if values.shape != field.uz.shape:
            raise ValueError(f"values must have the grid's shape {field.uz.shape}, got {values.shape}")
        self.field, self.outside = field, float(outside)
        self.nodes = np.ascontiguousarray(_pad(values, axis_value=None, wall_value=None))

    def at(self, points) -> np.ndarray:
        """The values (N,) at Cartesian points (N, 3), m."""
        pts = np.ascontiguousarray(points, dtype=float)
        f = self.field
        out = np.empty(len(pts))
        sample_scalar(pts, f.sampling_tables(), self.nodes, self.outside, out)
        return out
