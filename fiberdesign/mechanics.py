"""Fiber mechanics: bond stiffness of a bead chain from Euler-Bernoulli theory.

For a round fiber of diameter d and Young's modulus E, cut into bonds of rest
length L0 (sphere-centre spacing), with A = pi d²/4, I = pi d⁴/64,
J = pi d⁴/32 and G = E / (2 (1 + nu)):

    k_r = E_a A / L0     (N/m,     axial)
    k_s = 12 E I / L0³   (N/m,     shear, the end stiffness of a clamped beam)
    k_t = G J / L0       (N m/rad, twist)
    k_b = E I / L0       (N m/rad, bending)

These are the coefficients of LAMMPS ``bond_style bpm/rotational`` (given in
the order k_r, k_s, k_t, k_b). E is the fiber's bending modulus (what the
bending calibration measures). The axial modulus follows the paper's bond
(its Fig. 4 and 11): a bar of the particle material (E_c, the contact
modulus, Table 1: 100 MPa) whose radius lambda a sets the flexibility,
E = E_c lambda⁴, so that its axial stiffness is E_c lambda² = sqrt(E E_c):
19 MPa for the Table 4 fibers. A chain as soft in tension as in bending
(E_a = E = 3.7 MPa) tears at 50 % strain under the drag of the throat flow.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .scene import Fiber


@dataclass(frozen=True)
class BondStiffness:
    """bpm/rotational stiffnesses of one bond, SI."""

    axial: float  # k_r, N/m
    shear: float  # k_s, N/m
    twist: float  # k_t, N m/rad
    bending: float  # k_b, N m/rad
    rest_length: float  # L0, m

    @classmethod
    def for_fiber(cls, fiber: Fiber, youngs_modulus: float | None = None,
                  shear_softening: float = 1.0) -> "BondStiffness":
        """Stiffness of the bonds of ``fiber`` at its bond modulus (optionally at another modulus, Pa), the
        shear stiffness times ``shear_softening`` (``Numerics.bond_shear_softening``)."""
        E = fiber.bond_modulus if youngs_modulus is None else youngs_modulus
        axial_modulus = math.sqrt(E * fiber.contact_modulus)
        L0 = fiber.bond_length
        if L0 <= 0:
            raise ValueError("a one-sphere particle has no bonds")
        d = fiber.diameter
        area = math.pi * d**2 / 4
        inertia = math.pi * d**4 / 64
        polar = math.pi * d**4 / 32
        shear_modulus = E / (2 * (1 + fiber.poisson_ratio))
        return cls(axial=axial_modulus * area / L0, shear=12 * E * inertia / L0**3 * shear_softening,
                   twist=shear_modulus * polar / L0, bending=E * inertia / L0, rest_length=L0)


def second_moment(diameter: float) -> float:
    """I = pi d⁴ / 64 of a round section, m⁴."""
    return math.pi * diameter**4 / 64


def simply_supported_deflection(load: float, span: float, load_offset: float, modulus: float,
                                inertia: float) -> float:
    """Deflection under the loads of a simply supported beam, m.

    Two equal loads ``load/2`` at ``load_offset`` = a from each support (for
    a = span/2 this is one central load ``load``):
    w(a) = P a² (3 L - 4 a) / (6 E I) with P = load/2 per point; at a = L/2,
    w = F L³ / (48 E I) (the paper's eq. 7).
    """
    a, L = load_offset, span
    if math.isclose(a, L / 2):
        return load * L**3 / (48 * modulus * inertia)
    return (load / 2) * a**2 * (3 * L - 4 * a) / (6 * modulus * inertia)


def modulus_from_deflection(deflection: float, load: float, span: float, load_offset: float,
                            inertia: float) -> float:
    """Invert :func:`simply_supported_deflection` for E, Pa."""
    return simply_supported_deflection(load, span, load_offset, 1.0, inertia) / deflection


# ---------------------------------------------------------------- bond energy
def _qmul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product of (..., 4) quaternions (w, x, y, z)."""
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack([pw * qw - px * qx - py * qy - pz * qz,
                     pw * qx + px * qw + py * qz - pz * qy,
                     pw * qy - px * qz + py * qw + pz * qx,
                     pw * qz + px * qy - py * qx + pz * qw], axis=-1)


def _qconj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def _qrotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate (..., 3) vectors v by unit quaternions q."""
    vq = np.concatenate([np.zeros(v.shape[:-1] + (1,)), v], axis=-1)
    return _qmul(_qmul(q, vq), _qconj(q))[..., 1:]


def _rotation_vector(q: np.ndarray) -> np.ndarray:
    """Axis * angle (rad) of unit quaternions, angle in [0, pi]."""
    q = np.where(q[..., :1] < 0, -q, q)
    s = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    angle = 2 * np.arctan2(s, q[..., :1])
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(s > 1e-300, angle / s, 2.0)
    return q[..., 1:] * scale


def _quat_from_rotation_vector(phi: np.ndarray) -> np.ndarray:
    angle = np.linalg.norm(phi, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        axis = np.where(angle > 1e-300, phi / angle, 0.0)
    return np.concatenate([np.cos(angle / 2), axis * np.sin(angle / 2)], axis=-1)


def bond_energy(x: np.ndarray, quat: np.ndarray, pairs: np.ndarray, r0: np.ndarray,
                k: BondStiffness) -> float:
    """Elastic energy of bpm/rotational bonds, J.

    For each bond (i, j) with i the lower atom ID, r = x_i - x_j and r0 its
    rest vector (the bond as created, with identity orientations). In the
    frame of sphere j, with relative rotation phi = rotvec(q_j* q_i) split into
    twist psi (along the bond) and bend theta (across it):

        U = k_r/2 (|r| - |r0|)² + k_s/2 |u_s|² + k_b/2 theta² + k_t/2 psi²,
        u_s = transverse part of (q_j* r q_j - R(phi/2) r0),

    the shear offset of the bond from the mean orientation of its two spheres
    (Wang 2009; equal to the model's force law to second order in the strains).

    Parameters
    ----------
    x : (N, 3) positions, m
    quat : (N, 4) orientations (w, x, y, z)
    pairs : (B, 2) row indices (i, j) into x, i the lower atom ID
    r0 : (B, 3) rest bond vectors x_i - x_j, m
    """
    i, j = pairs[:, 0], pairs[:, 1]
    r = x[i] - x[j]
    qj_inv = _qconj(quat[j])
    rb = _qrotate(qj_inv, r)
    phi = _rotation_vector(_qmul(qj_inv, quat[i]))
    n = r0 / np.linalg.norm(r0, axis=1, keepdims=True)
    psi = np.sum(phi * n, axis=1)
    theta = np.linalg.norm(phi - psi[:, None] * n, axis=1)
    u = rb - _qrotate(_quat_from_rotation_vector(phi / 2), r0)
    u_s = u - np.sum(u * n, axis=1, keepdims=True) * n
    stretch = np.linalg.norm(r, axis=1) - np.linalg.norm(r0, axis=1)
    return float(0.5 * np.sum(k.axial * stretch**2 + k.shear * np.sum(u_s**2, axis=1)
                              + k.bending * theta**2 + k.twist * psi**2))


def viscoelastic_damping(restitution: float, modulus: float, poisson: float, diameter: float, mass: float,
                         speed: float = 1.0) -> float:
    """LAMMPS's ``damping viscoelastic`` coefficient eta_n0 (1/(m s)) giving ``restitution`` at ``speed``.

    Two equal spheres (R* = d/4, m* = m/2, E* = E / (2 (1 - nu²))) with the
    Hertz force k delta^(3/2), k = 4/3 E* sqrt(R*), and the damping
    eta_n0 a m* d(delta)/dt, a = sqrt(R* delta). Scaled by delta_0 =
    (m* v² / k)^(2/5) and t_0 = delta_0 / v the collision depends on one group,
    beta = eta_n0 sqrt(R* delta_0) t_0; beta(e) is found by integrating the
    scaled collision (scipy solve_ivp) and inverting (brentq). Cohesive (JKR)
    contacts in LAMMPS cannot use ``coeff_restitution`` damping; this gives the
    same restitution at ``speed`` (it varies slowly with speed, as v^(-1/5) in beta).
    """
    from scipy.integrate import solve_ivp
    from scipy.optimize import brentq

    r_eff, m_eff = diameter / 4, mass / 2
    e_eff = modulus / (2 * (1 - poisson**2))
    k = 4 / 3 * e_eff * math.sqrt(r_eff)
    delta0 = (m_eff * speed**2 / k) ** 0.4
    t0 = delta0 / speed

    def rebound(beta: float) -> float:
        def rhs(_, y):
            x, v = y
            x = max(x, 0.0)
            return [v, -x**1.5 - beta * math.sqrt(x) * v]

        def separated(_, y):
            return y[0]

        separated.terminal, separated.direction = True, -1
        sol = solve_ivp(rhs, (0, 50), [1e-12, 1.0], events=separated, rtol=1e-10, atol=1e-12, max_step=0.01)
        events = sol.y_events[0]
        return -events[0][1] if len(events) else 0.0  # overdamped: no rebound

    beta = brentq(lambda b: rebound(b) - restitution, 1e-6, 50.0, xtol=1e-10)
    return beta / (math.sqrt(r_eff * delta0) * t0)
