"""Pictures of a FlowField: speed map with streamlines, centreline velocity and pressure."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fiberdesign.figures import figure_and_axes, finish


def plot_field(field, path: str | Path | None = None, title: str = "", *, ax=None):
    """Speed ‖u‖ in the r-z plane with streamlines, and the centreline profiles; returns the Figure (saved to
    ``path`` if given). ``ax``: three Axes to draw on (the field, the centreline velocity, the centreline
    pressure; default: a new figure, the field across its top)."""
    from matplotlib.figure import Figure

    L, R = float(field.z_faces[-1]), float(field.wall.max())
    nz, nr = 400, 120
    z = np.linspace(0, L, nz)
    r = np.linspace(-R, R, 2 * nr)
    Z, Rr = np.meshgrid(z, r)
    pts = np.column_stack([Z.ravel(), Rr.ravel(), np.zeros(Z.size)])
    u = field.velocity(pts)
    speed = np.linalg.norm(u, axis=1).reshape(Z.shape)
    if ax is None:
        fig = Figure(figsize=(11, 7.5))
        ax, ax1, ax2 = fig.add_subplot(2, 1, 1), fig.add_subplot(2, 2, 3), fig.add_subplot(2, 2, 4)
        own = True
    else:
        fig, (ax, ax1, ax2) = figure_and_axes(ax, figsize=(11, 7.5), ncols=3)
        own = False
    mesh = ax.pcolormesh(Z * 1e3, Rr * 1e3, speed, shading="auto", cmap="viridis")
    fig.colorbar(mesh, ax=ax, label="speed (m/s)")
    ux, uy = u[:, 0].reshape(Z.shape), u[:, 1].reshape(Z.shape)
    ax.streamplot(z * 1e3, r * 1e3, ux, uy, color="w", density=1.2, linewidth=0.5, arrowsize=0.6)
    wall = np.array([field.wall[np.clip(np.searchsorted(field.z, zz), 0, len(field.z) - 1)] for zz in z])
    ax.plot(z * 1e3, wall * 1e3, "k", lw=1.5)
    ax.plot(z * 1e3, -wall * 1e3, "k", lw=1.5)
    ax.set_xlabel("x along the pipe (mm)")
    ax.set_ylabel("r (mm)")
    ax.set_aspect("equal")
    ax.set_title(title or "flow field")
    centre = np.column_stack([z, np.zeros(nz), np.zeros(nz)])
    ax1.plot(z * 1e3, field.velocity(centre)[:, 0])
    ax1.set_xlabel("x (mm)")
    ax1.set_ylabel("centreline velocity (m/s)")
    p_centre = np.interp(z, field.z, field.p[:, 0])
    ax2.plot(z * 1e3, p_centre / 1e3)
    ax2.set_xlabel("x (mm)")
    ax2.set_ylabel("centreline pressure (kPa)")
    return finish(fig, path, dpi=110, own=own)
