"""Bending calibration: the paper's three-point test (its Fig. 11).

A fiber lies along x, simply supported at its end spheres, with a small load
F at mid-span (split over the two middle spheres when the sphere count is
even). Damped dynamics bring it to rest; its static deflection w under the
load gives the measured modulus by inverting Euler-Bernoulli:

    w = F L³ / (48 E I),  I = pi d⁴ / 64,  L = (N - 1) L0 the span,

or, for two loads F/2 at a distance a from each support,
w(a) = (F/2) a² (3 L - 4 a) / (6 E I). The target modulus sets the bond
stiffness (:mod:`fiberdesign.mechanics`), so E_measured / E_target - 1 is the
discretisation error of the bead chain.

The analog of the paper's Fig. 11b: a bond of radius lambda r in a material of
modulus E_p bends like a fiber of modulus E_p lambda⁴, so a list of bond-radius
multipliers maps to a list of target moduli.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import InputError
from .mechanics import modulus_from_deflection, second_moment
from .scene import Fiber, Scene

PAPER_MODULI = (0.5e6, 1e6, 3.7e6, 5e6, 50e6)  # Pa, the must-show list of the foundation issue
DEFLECTION_FRACTION = 2e-3  # target deflection / span: small, linear regime
SETTLE_RATES = 16.0  # run until exp(-16) ~ 1e-7 of the initial transient is left
TOLERANCE = 1e-8  # relative change of w between checks that counts as at rest


@dataclass(frozen=True)
class BendingPoint:
    """One calibration run."""

    spheres: int
    target_modulus: float  # Pa
    measured_modulus: float  # Pa
    deflection: float  # m, under the load
    load: float  # N, total
    span: float  # m, between the supports
    steps: int
    timestep: float  # s
    wall_time: float  # s
    bond_radius_multiplier: float | None = None

    @property
    def relative_error(self) -> float:
        """E_measured / E_target - 1."""
        return self.measured_modulus / self.target_modulus - 1


@dataclass(frozen=True)
class BendingCalibration:
    """Measured against target modulus over a list of runs."""

    points: tuple[BendingPoint, ...]
    fiber: Fiber

    def table(self):
        """A pandas DataFrame, one row per run, moduli in MPa."""
        import pandas as pd

        rows = [{
            "spheres": p.spheres,
            "bond_radius_multiplier": p.bond_radius_multiplier,
            "E_target (MPa)": p.target_modulus / 1e6,
            "E_measured (MPa)": p.measured_modulus / 1e6,
            "error (%)": 100 * p.relative_error,
            "deflection (um)": p.deflection * 1e6,
            "load (uN)": p.load * 1e6,
            "steps": p.steps,
            "wall time (s)": p.wall_time,
        } for p in self.points]
        return pd.DataFrame(rows)

    @property
    def max_abs_error(self) -> float:
        """Largest |E_measured / E_target - 1|."""
        return max(abs(p.relative_error) for p in self.points)

    def to_dict(self) -> dict:
        return {"fiber": dataclasses.asdict(self.fiber),
                "points": [dict(dataclasses.asdict(p), relative_error=p.relative_error) for p in self.points],
                "max_abs_error": self.max_abs_error}

    def to_json(self, path: str | Path | None = None) -> str:
        text = json.dumps(self.to_dict(), indent=2)
        if path is not None:
            Path(path).write_text(text)
        return text

    def plot(self, path: str | Path | None = None, *, ax=None):
        """Measured against target modulus (and against the multiplier when used); ``ax``: two Axes
        (default: a new figure). Returns the Figure (saved to ``path`` if given)."""
        from .figures import figure_and_axes, finish

        by_multiplier = any(p.bond_radius_multiplier is not None for p in self.points)
        own = ax is None
        fig, axes = figure_and_axes(ax, figsize=(10, 4.2), ncols=2)
        ax = axes[0]
        targets = np.array([p.target_modulus for p in self.points]) / 1e6
        lo, hi = targets.min() / 1.5, targets.max() * 1.5
        ax.plot([lo, hi], [lo, hi], "k--", lw=1, label="E measured = E target")
        for n in sorted({p.spheres for p in self.points}):
            pts = [p for p in self.points if p.spheres == n]
            ax.plot([p.target_modulus / 1e6 for p in pts], [p.measured_modulus / 1e6 for p in pts], "o",
                    label=f"{n} spheres")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("target Young's modulus (MPa)")
        ax.set_ylabel("measured Young's modulus (MPa)")
        ax.set_title("three-point bending, w = FL³/(48EI)")
        ax.legend()
        ax = axes[1]
        for n in sorted({p.spheres for p in self.points}):
            pts = sorted((p for p in self.points if p.spheres == n), key=lambda p: p.target_modulus)
            xs = [p.bond_radius_multiplier if by_multiplier else p.target_modulus / 1e6 for p in pts]
            ax.plot(xs, [100 * p.relative_error for p in pts], "o-", label=f"{n} spheres")
        ax.axhspan(-2, 2, color="0.9", label="±2 %")
        ax.axhline(0, color="k", lw=0.8)
        if by_multiplier:
            ax.set_xlabel("bond radius multiplier (bond radius / sphere radius)")
        else:
            ax.set_xscale("log")
            ax.set_xlabel("target Young's modulus (MPa)")
        ax.set_ylabel("error of measured E (%)")
        ax.legend()
        return finish(fig, path, own=own)


def moduli_from_multipliers(multipliers, particle_modulus: float) -> list[float]:
    """Fiber modulus of bonds of radius lambda r in a material of modulus E_p: E_p lambda⁴, Pa."""
    return [particle_modulus * lam**4 for lam in multipliers]


def bend_once(fiber: Fiber, folder: str | Path, *, scene: Scene | None = None,
              timestep_multiplier: float = 1.0, max_chunks: int = 60) -> BendingPoint:
    """One three-point bending run of ``fiber`` (its own modulus is the target).

    Raises
    ------
    InputError
        For a fiber of fewer than 3 spheres (no mid-span to load).
    """
    from .engine import Engine, build_fiber_system

    if fiber.spheres < 3:
        raise InputError("Fiber.spheres", ">= 3 for a bending test", fiber.spheres)
    scene = (scene or Scene()).replace(fiber=fiber)
    n = fiber.spheres
    L0 = fiber.bond_length
    span = (n - 1) * L0
    inertia = second_moment(fiber.diameter)
    E = fiber.bond_modulus
    load = 48 * E * inertia * DEFLECTION_FRACTION * span / span**3
    if n % 2:
        loaded = [n // 2 + 1]
        offset = span / 2
    else:
        loaded = [n // 2, n // 2 + 1]
        offset = (n // 2 - 1) * L0
    # fundamental mode of the pinned beam: omega_1 = (pi/L)² sqrt(E I / (m/L))
    omega1 = (math.pi / span) ** 2 * math.sqrt(E * inertia / (n * fiber.sphere_mass / span))
    m = fiber.sphere_mass
    a = fiber.diameter / 2
    gamma_t = 2 * m * omega1  # mass-proportional damping: every mode decays at rate omega_1
    gamma_r = 2 * (0.4 * m * a * a) * omega1

    start = time.perf_counter()
    with Engine(folder) as engine:
        system = build_fiber_system(engine, scene, walls=False, viscosity=None, max_speed=0.0,
                                    timestep_multiplier=timestep_multiplier)
        engine.add_fibers([[scene.geometry.length / 2, 0.0, 0.0]], [[1.0, 0.0, 0.0]])
        engine.include("bending_test.lmp", id_first=1, id_last=n, load_ids=" ".join(map(str, loaded)),
                       load_per_sphere=load / len(loaded), gamma_t=gamma_t, gamma_r=gamma_r)
        engine.scale_rotational_inertia(scene.numerics.rotational_inertia)  # the inertia the step was chosen for
        chunk = max(100, int(math.ceil(SETTLE_RATES / omega1 / system.timestep / 8)))
        previous = math.nan
        deflection = math.nan
        for _ in range(max_chunks):
            engine.run(chunk, chunk=chunk)
            ids = engine.ids()
            z = engine.positions()[:, 2]
            by_id = dict(zip(ids.astype(int), z))
            supports = (by_id[1] + by_id[n]) / 2
            deflection = supports - float(np.mean([by_id[i] for i in loaded]))
            if math.isfinite(previous) and abs(deflection - previous) <= TOLERANCE * abs(deflection):
                break
            previous = deflection
        steps = engine.step
    return BendingPoint(spheres=n, target_modulus=E,
                        measured_modulus=modulus_from_deflection(deflection, load, span, offset, inertia),
                        deflection=deflection, load=load, span=span, steps=steps, timestep=system.timestep,
                        wall_time=time.perf_counter() - start)


def calibrate_bending(fiber: Fiber | None = None, moduli=None, *, spheres=None, multipliers=None,
                      folder: str | Path | None = None, progress=None) -> BendingCalibration:
    """Three-point bending over target moduli and sphere counts.

    Parameters
    ----------
    fiber : Fiber, optional
        Geometry and material (default: the Table 4 fiber).
    moduli : sequence of float, optional
        Target Young's moduli, Pa (default: 0.5, 1, 3.7, 5, 50 MPa).
    spheres : sequence of int, optional
        Sphere counts to try (default: the fiber's own; the paper's Table 1 uses 25).
    multipliers : sequence of float, optional
        Bond-radius multipliers instead of moduli: E = E_contact lambda⁴.
    folder : path, optional
        Where the LAMMPS logs go (default: a temporary folder).
    progress : callable, optional
        Called with (done, total, point) after each run.
    """
    fiber = fiber or Fiber()
    if multipliers is not None:
        for lam in multipliers:
            if not (math.isfinite(lam) and lam > 0):
                raise InputError("calibrate_bending.multipliers", "finite numbers > 0", lam)
        moduli = moduli_from_multipliers(multipliers, fiber.contact_modulus)
    moduli = list(PAPER_MODULI if moduli is None else moduli)
    spheres = (fiber.spheres,) if spheres is None else tuple(spheres)
    # every trial fiber is built (and so validated) before the first run starts
    jobs = [(dataclasses.replace(fiber, spheres=n, youngs_modulus=E, stiffness_calibration=1.0),
             None if multipliers is None else multipliers[i]) for n in spheres for i, E in enumerate(moduli)]
    for trial, _ in jobs:
        if trial.spheres < 3:
            raise InputError("Fiber.spheres", ">= 3 for a bending test", trial.spheres)
    points = []
    with tempfile.TemporaryDirectory(prefix="fiberdesign-bending-") as tmp:
        root = Path(folder) if folder is not None else Path(tmp)
        for k, (trial, lam) in enumerate(jobs):
            point = bend_once(trial, root / f"bend_n{trial.spheres}_E{trial.youngs_modulus:.4g}")
            point = dataclasses.replace(point, bond_radius_multiplier=lam)
            points.append(point)
            if progress is not None:
                progress(k + 1, len(jobs), point)
    return BendingCalibration(points=tuple(points), fiber=fiber)
