"""The flows the fibers move in: the analytic ones of the validations, and a field continued past its outlet.

Any object with ``evaluate(points) -> (u, grad_p, vorticity)``, each (N, 3),
is a flow: a :class:`fiberdesign.flowfield.FlowField`, or the analytic flows
here. The forces a flow exerts on the spheres are :mod:`fiberdesign.forces`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


class Flow(Protocol):
    def evaluate(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


# ------------------------------------------------------------ analytic flows
class Quiescent:
    """Fluid at rest: u = 0, grad p = 0 (hydrostatics is in the weight), Omega = 0."""

    def evaluate(self, points):
        zero = np.zeros((len(points), 3))
        return zero, zero.copy(), zero.copy()


@dataclass(frozen=True)
class SimpleShear:
    """u = (shear_rate y, 0, 0); Omega = (0, 0, -shear_rate); grad p = 0."""

    shear_rate: float  # 1/s

    def evaluate(self, points):
        points = np.asarray(points, dtype=float)
        u = np.zeros_like(points)
        u[:, 0] = self.shear_rate * points[:, 1]
        vorticity = np.zeros_like(points)
        vorticity[:, 2] = -self.shear_rate
        return u, np.zeros_like(points), vorticity


@dataclass(frozen=True)
class Poiseuille:
    """Developed laminar flow along x in a pipe of radius R: u_x = 2U(1 - r²/R²),
    dp/dx = -8 mu U / R², Omega = (4U / R²)(0, -z, y); zero outside the pipe."""

    radius: float  # m
    mean_speed: float  # m/s
    viscosity: float  # Pa s

    def evaluate(self, points):
        points = np.asarray(points, dtype=float)
        y, z = points[:, 1], points[:, 2]
        R, U = self.radius, self.mean_speed
        inside = (y * y + z * z) <= R * R
        u, grad_p, vorticity = np.zeros_like(points), np.zeros_like(points), np.zeros_like(points)
        u[:, 0] = np.where(inside, 2 * U * (1 - (y * y + z * z) / R**2), 0.0)
        grad_p[:, 0] = np.where(inside, -8 * self.viscosity * U / R**2, 0.0)
        vorticity[:, 1] = np.where(inside, -4 * U * z / R**2, 0.0)
        vorticity[:, 2] = np.where(inside, 4 * U * y / R**2, 0.0)
        return u, grad_p, vorticity


class OutletJet:
    """A flow continued past the outlet as a straight jet: a point beyond the outlet sees the flow
    of the outlet section at its radius, clamped to the outlet's radius.

    Fibers leaving the throat keep moving with the jet until they are removed,
    instead of stopping where the solved field ends (a sphere of a fiber that
    spreads beyond the throat's radius there would otherwise meet still fluid
    while its neighbours move at the jet's speed, and tear the fiber).
    """

    def __init__(self, flow, outlet_x: float, outlet_radius: float):
        self.flow, self.outlet_x, self.radius = flow, outlet_x * (1 - 1e-9), outlet_radius * (1 - 1e-6)

    def evaluate(self, points):
        points = np.asarray(points, dtype=float)
        beyond = points[:, 0] > self.outlet_x
        if beyond.any():
            points = points.copy()
            p = points[beyond]
            p[:, 0] = self.outlet_x
            r = np.hypot(p[:, 1], p[:, 2])
            scale = np.where(r > self.radius, self.radius / np.maximum(r, 1e-300), 1.0)
            p[:, 1:] *= scale[:, None]
            points[beyond] = p
        return self.flow.evaluate(points)

    def sampling_tables(self):
        """(outlet x, outlet radius, the field's sampling tables) when the flow is a tabulated field, else None."""
        tables = getattr(self.flow, "sampling_tables", None)
        return None if tables is None else (self.outlet_x, self.radius, tables())
