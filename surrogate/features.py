"""Dimensionless groups of a design point: the paper's physics, vectorised (the formulas:
:mod:`fiberdesign.groups`).

For design values (SI columns named as in :data:`fiberdesign.surrogate.variables.VARIABLES`;
a missing variable takes the base scene's value) and the base scene's
constants (fiber diameter and density, fluid density, pipe diameter, pumped
fluid mass):

* aspect ratio c = L/d; fiber volume fraction phi = loading / rho_fiber;
* crowding number N = 2/3 phi c² and floc diameter D_floc = L/2 (1 + N/c)
  (the paper's eq. 8, Kerekes; Switzer 2002); beta = D_floc / D_restriction;
* mean pipe speed U = m_dot / (rho pi D²/4); Reynolds numbers of the pipe,
  rho U D / mu, and of the throat, 4 m_dot / (pi D_t mu);
* elastoviscous stiffness S = E_b I / (mu U L³), I = pi d⁴/64, with
  E_b the bonds' modulus (Young's modulus x ``Fiber.stiffness_calibration``);
* drag viscosity mu_d = mu f(Re_p), Re_p = rho U d / mu, f the engine's Schiller-Naumann factor
  (:func:`fiberdesign.drag.drag_factor`): the drag on a sphere of a fiber held against the mean flow is
  3 pi mu_d d U, so mu_d is how hard the fluid pushes on a plug (at 1 kg/s Re_p is 53 at 60 cP and
  263 at 12 cP: the drag falls far less than mu at low viscosity, and not at all in the Newton regime);
* cohesion number Co = w / (mu U) (work of cohesion against viscous stress
  times length);
* fibers pumped n = loading x pumped volume / fiber mass (the pumped volume: the base scene's, or the
  one a design check asks about), and the fibers' volume pumped, phi x pumped volume;
* the geometry's groups: L / D_t (fiber length over restriction diameter), L / d (the aspect ratio c) and
  D_t / d.

The monotone model inputs (:data:`MODEL_FEATURES`) carry a Table 3 sign each
that agrees with every variable they contain: S rises with E and falls with mu
and U; Co rises with w and falls with mu and U; beta and n rise with the
loading. The Reynolds numbers (rate up, viscosity down) would break that and
are kept for the record only. The ``exposure`` set puts ln n first: the
catch-hazard model takes it as the exposure (weight 1), not as a fitted input.
The ``+geometry`` sets (runs that vary the fiber length or the restriction
diameter) add ln(L/D_t) (+1) and ln(L/d) (+1): beta's signs, and beta's order (the length matters at least
as much as the hole).
"""

from __future__ import annotations

import math

import numpy as np

from fiberdesign import groups
from fiberdesign.drag import drag_factor

from .variables import VARIABLES, check_design_arrays

# model inputs: name -> (transform, sign); "log" features are natural logs
MODEL_FEATURES = {
    "raw": {"log_loading": +1, "log_stiffness": +1, "log_rate": -1, "log_viscosity": -1, "cohesion": +1},
    "physics": {"log_elastoviscous": +1, "log_beta": +1, "log_fibers_pumped": +1, "cohesion_number": +1},
}
MODEL_FEATURES["combined"] = {**MODEL_FEATURES["physics"], "log_rate": -1, "log_viscosity": -1}
# the exposure form (classifier.MonotoneHazard): the exposure first, with weight 1 (sign 0: not a fitted slope).
# Per fiber pumped (ln n): the hazard per fiber may only rise with the loading, so ln(expected plugs) rises at
# least as ln loading. Per volume pumped (ln V): the loading is a monotone input like the others, so the
# expected plugs may rise more slowly than the fibers pumped (a denser stream can catch a smaller share of its
# fibers); both scale with V at a fixed loading, so both answer for another pumped volume alike.
EXPOSURE = "log_fibers_pumped"
VOLUME_EXPOSURE = "log_pumped_volume"
FIBER_VOLUME_EXPOSURE = "log_fiber_volume_pumped"  # the geometry sets' (below): m³ of fiber pumped
EXPOSURES = (EXPOSURE, VOLUME_EXPOSURE, FIBER_VOLUME_EXPOSURE)
MODEL_FEATURES["exposure"] = {EXPOSURE: 0, **MODEL_FEATURES["raw"]}
MODEL_FEATURES["exposure_physics"] = {EXPOSURE: 0, "log_elastoviscous": +1, "log_beta": +1, "cohesion_number": +1,
                                      "log_rate": -1, "log_viscosity": -1}
MODEL_FEATURES["volume"] = {VOLUME_EXPOSURE: 0, **MODEL_FEATURES["raw"]}
# the viscosity through the drag it makes (falls with mu, rises with the rate: both signs agree with Table 3)
MODEL_FEATURES["exposure_drag"] = {EXPOSURE: 0, "log_loading": +1, "log_stiffness": +1, "log_rate": -1,
                                   "log_drag_viscosity": -1, "cohesion": +1}
# each of the sets whose inputs agree with the geometry's signs once more for runs that vary the fiber length
# or the restriction diameter (training.geometry_candidates), with two inputs of the paper's groups: ln(L/D_t)
# (+1: beta = D_floc / D_t rises with it, eq. 8) and ln(L/d) (+1: the floc grows with the aspect ratio c, as
# D_floc = L/2 (1 + N/c) with N = 2/3 phi c^2 does). Their slopes w1, w2 >= 0 give ln L the slope w1 + w2 and
# ln D_t -w1: P falls with the hole and rises with the length at least as steeply, as beta does
# (d ln beta / d ln L = 1 + N/(c + N) >= 1 = -d ln beta / d ln D_t). The first form, ln(D_t/d) (-1) in place of
# ln(L/d), ordered them the other way; fitted on the geometry batches its slope sat at its bound, 0, in the
# hazard and the gate (96 % and 100 % of the bootstrap refits), so P fell with D_t exactly as steeply as it
# rose with L, where the batches' free fit (studies/geometry_slopes.py) gives L 3.1 and D_t -1.7 per ln
# (docs/surrogate.md, "The geometry"). An exposure set's exposure becomes the fibers' volume pumped, not their
# number: at one fiber length the two differ by a constant (the intercept's), but at a fixed loading longer
# fibers are fewer, so per fiber the exposure falls as L rises and no sign on ln(L/D_t) could keep P from
# falling with L. The sets with S = E I / (mu U L^3) are left out: S falls with L, against the fiber length's
# sign.
GEOMETRY = "+geometry"
GEOMETRY_INPUTS = {"log_length_ratio": +1, "log_aspect_ratio": +1}
# inputs the pairwise forms pair with each other not at all: both of the geometry's lie on the fiber length's
# axis, so their product is quadratic in ln L, which the fast table's multilinear nodes, and its band from the
# refits at the box's corners, cannot carry (surrogate.table; with the product the band missed by 0.37)
UNPAIRED = tuple(GEOMETRY_INPUTS)
GEOMETRY_SETS = ("raw", "exposure", "volume", "exposure_drag")
for _name in GEOMETRY_SETS:
    _inputs = {k: v for k, v in MODEL_FEATURES[_name].items() if k != EXPOSURE}
    _exposure = {FIBER_VOLUME_EXPOSURE: 0} if EXPOSURE in MODEL_FEATURES[_name] else {}
    MODEL_FEATURES[_name + GEOMETRY] = {**_exposure, **_inputs, **GEOMETRY_INPUTS}
# each set once more with a blend's particle share as an input of no set sign (training.blend_candidates: used
# when the training runs vary it)
BLEND = "+blend"
for _name in list(MODEL_FEATURES):
    MODEL_FEATURES[_name + BLEND] = {**MODEL_FEATURES[_name], "particle_share": 0}
EXPOSURE_SETS = ("exposure", "exposure_physics", "volume", "exposure_drag")
EXPOSURE_SETS += tuple(name + GEOMETRY for name in EXPOSURE_SETS if name in GEOMETRY_SETS)
EXPOSURE_SETS += tuple(name + BLEND for name in EXPOSURE_SETS)
# a feature set whose input combines variables (mu_d of the rate and the viscosity) gives the fast table
# (surrogate.table) that quantity as the coordinate of one variable's axis: every input of the set is then
# linear in the log of an axis coordinate, and the table is exact between its nodes (variable -> quantity)
AXIS_QUANTITIES = {"exposure_drag": {"viscosity": "drag_viscosity"}}
for _name in MODEL_FEATURES:  # its +geometry and +blend variants alike
    if _name.startswith("exposure_drag+"):
        AXIS_QUANTITIES[_name] = AXIS_QUANTITIES["exposure_drag"]


def design_values(values, base) -> dict[str, np.ndarray]:
    """Every variable as an SI array: from ``values`` (mapping or DataFrame) or the base scene."""
    n = len(next(iter(values.values()))) if isinstance(values, dict) and values else len(values)
    out = {}
    for name, var in VARIABLES.items():
        if name in values:
            out[name] = np.asarray(values[name], dtype=float).reshape(-1)
        else:
            out[name] = np.full(n, var.of(base))
    return out


def drag_viscosity(rate, viscosity, base):
    """mu_d = mu f(Re_p), Re_p = rho U d / mu at the mean pipe speed U (Pa s; numpy arrays or numbers; the base
    scene's fluid density, fiber diameter and pipe diameter): numpy alone, so the fast table reads it too."""
    rho = base.fluid.density
    speed = groups.mean_speed(np.asarray(rate, float), rho, base.geometry.pipe_diameter)
    return viscosity * drag_factor(groups.particle_reynolds(rho, speed, base.fiber.diameter, viscosity))


AXIS_QUANTITY = {"drag_viscosity": drag_viscosity}  # name -> f(rate, viscosity, base), for AXIS_QUANTITIES


def throat_reynolds(rate, viscosity, restriction_diameter):
    """Re_t = 4 m_dot / (pi D_t mu) = rho U_t D_t / mu (SI inputs, numbers or arrays)."""
    return groups.reynolds(rate, restriction_diameter, viscosity)


def pumped_volume(base) -> float:
    """m³ of fluid the base scene pumps: injection time x mass rate / density (a campaign with a fixed pumped
    mass pumps this at every rate)."""
    return base.operation.injection_time * base.operation.mass_flow_rate / base.fluid.density


def checked_volume(volume: float | None, training: float, exposure: bool) -> float | None:
    """``volume`` (m³) for a model whose runs pumped ``training`` m³: None when it is that volume (or not
    given), refused unless the model has the exposure form, which answers for any volume."""
    from fiberdesign.errors import InputError

    if volume is None or np.isclose(volume, training, rtol=1e-9, atol=0):
        return None
    if not exposure:
        raise InputError("pumped volume", f"the training runs' {training * 1e3:.4g} L for a model without the "
                         "fibers pumped as exposure", f"{volume:g} m**3")
    return volume


def physics_features(values, base, volume: float | None = None) -> "pandas.DataFrame":  # noqa: F821
    """The dimensionless groups (module docstring) and the model inputs, one row per design point;
    ``volume``: m³ of fluid pumped (default :func:`pumped_volume` of the base)."""
    import pandas as pd

    check_design_arrays(values)
    v = design_values(values, base)
    fiber, fluid, geometry = base.fiber, base.fluid, base.geometry
    d, rho_p, rho = fiber.diameter, fiber.density, fluid.density
    L, D_t, mu, mdot = v["fiber_length"], v["restriction_diameter"], v["viscosity"], v["rate"]
    D = geometry.pipe_diameter
    c = L / d
    fiber_share = 1.0 - v["particle_share"]  # a blend's fibers carry the loading its particles leave
    phi = fiber_share * v["loading"] / rho_p
    floc = groups.floc_diameter(L, phi, c)
    U = groups.mean_speed(mdot, rho, D)
    S = groups.elastoviscous_number(v["stiffness"] * fiber.stiffness_calibration, d, mu, U, L)
    drag = drag_viscosity(mdot, mu, base)
    volume = pumped_volume(base) if volume is None else volume
    fiber_mass = rho_p * (math.pi * d**2 / 4 * (L - d) + math.pi * d**3 / 6)
    table = pd.DataFrame({
        "aspect_ratio": c, "volume_fraction": phi, "crowding_number": groups.crowding_number(phi, c),
        "floc_diameter_m": floc, "beta": floc / D_t, "pipe_speed_m_per_s": U,
        "reynolds_pipe": groups.reynolds(mdot, D, mu), "reynolds_throat": throat_reynolds(mdot, mu, D_t),
        "elastoviscous": S, "cohesion_number": groups.cohesion_number(v["cohesion"], mu, U),
        "drag_viscosity": drag,
        "fibers_pumped": fiber_share * v["loading"] * volume / fiber_mass,
    })
    table["log_elastoviscous"] = np.log(S)
    table["log_beta"] = np.log(table.beta)
    table["log_drag_viscosity"] = np.log(drag)
    table["log_fibers_pumped"] = np.log(table.fibers_pumped)
    table["log_pumped_volume"] = np.log(np.broadcast_to(volume, c.shape))
    table["log_fiber_volume_pumped"] = np.log(phi * volume)  # m³ of fiber pumped
    table["log_length_ratio"] = np.log(L / D_t)
    table["log_hole_ratio"] = np.log(D_t / d)
    table["log_aspect_ratio"] = np.log(c)
    for name in ("loading", "stiffness", "rate", "viscosity"):
        table[f"log_{name}"] = np.log(v[name])
    table["cohesion"] = v["cohesion"]
    table["particle_share"] = v["particle_share"]  # a blend's input (0: fibers alone)
    return table
