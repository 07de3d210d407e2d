"""Figures of runs: the summary PNG of a bridging run (time series and the fibers in the pipe)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .figures import figure_and_axes, finish


def plot_run(result, path: str | Path | None = None, positions: np.ndarray | None = None,
             molecules: np.ndarray | None = None, *, ax=None):
    """Time series (injected, passed, held, largest cluster) and the fibers at the end in the pipe.

    ``positions`` (N, 3) m, in atom-ID order; with ``molecules`` (N,) each fiber is drawn as its chain.
    ``ax``: two Axes to draw on (default: a new figure). Returns the Figure (saved to ``path`` if given).
    """
    import matplotlib

    s, scene = result.series, result.scene
    g = scene.geometry
    fig, (top, bottom) = figure_and_axes(ax, figsize=(9, 7), nrows=2, gridspec_kw={"height_ratios": [1.2, 1]})
    if len(s):
        for column, label in (("fibers_injected", "injected"), ("fibers_passed", "passed the throat"),
                              ("fibers_held", "held in the plug zone"), ("largest_cluster", "largest cluster")):
            top.plot(s["time"], s[column], label=label)
    if result.time_to_bridge is not None:
        top.axvline(result.time_to_bridge, color="k", ls="--", lw=1, label="bridged")
    top.set_xlabel("time (s)")
    top.set_ylabel("fibers")
    top.set_title(f"outcome: {result.outcome}  ({scene.operation.fiber_loading * 1:.3g} g/L, "
                  f"{scene.operation.mass_flow_rate:.3g} kg/s, {scene.fluid.viscosity * 1e3:.3g} cP, "
                  f"E {scene.fiber.youngs_modulus / 1e6:.3g} MPa"
                  + (f" x {scene.fiber.stiffness_calibration:g}" if scene.fiber.stiffness_calibration != 1 else "")
                  + ")")
    top.legend(loc="upper left", fontsize=8)
    if len(s) and "pressure_drop_Pa" in s and scene.numerics.coupling != "one-way":
        right = top.twinx()  # two-way: the inlet-outlet pressure drop, how a plug shows in the experiments
        right.plot(s["time"], s["pressure_drop_Pa"] / 1e3, color="k", lw=1.5, label="pressure drop")
        right.set_ylabel("inlet-outlet pressure drop (kPa)")
        right.legend(loc="upper right", fontsize=8)
    x = np.linspace(scene.domain_start, g.length, 200)
    wall = np.array([g.radius_at(v) for v in x]) * 1e3
    bottom.fill_between(x * 1e3, wall, wall.max() * 1.15, color="0.8")
    bottom.fill_between(x * 1e3, -wall, -wall.max() * 1.15, color="0.8")
    if positions is not None and len(positions):
        if molecules is None:
            bottom.scatter(positions[:, 0] * 1e3, positions[:, 1] * 1e3, s=4, c=positions[:, 2] * 1e3,
                           cmap="viridis")
        else:  # a fiber's spheres have consecutive IDs, in chain order
            cmap = matplotlib.colormaps["viridis"]
            r = g.pipe_diameter / 2
            for mol in np.unique(molecules):
                chain = positions[molecules == mol] * 1e3
                shade = 0.5 + 0.5 * np.clip(chain[:, 2].mean() / (r * 1e3), -1, 1)
                bottom.plot(chain[:, 0], chain[:, 1], "-", color=cmap(shade), lw=1.5, solid_capstyle="round")
    bottom.set_aspect("equal")
    bottom.set_xlabel("x (mm)")
    bottom.set_ylabel("y (mm)")
    bottom.set_title("fibers at the end (side view, colour: depth z)")
    return finish(fig, path, own=ax is None)
