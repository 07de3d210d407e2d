"""Bond stiffness from Euler-Bernoulli, beam formulas, and the bond-energy function."""

import math

import numpy as np
import pytest

from fiberdesign import Fiber
from fiberdesign.mechanics import (BondStiffness, bond_energy, modulus_from_deflection, second_moment,
                                   simply_supported_deflection)


def test_bond_stiffness_is_euler_bernoulli():
    f = Fiber(youngs_modulus=2e6, poisson_ratio=0.3, spheres=12)
    k = BondStiffness.for_fiber(f)
    d, L0, E = f.diameter, f.bond_length, 2e6
    A, I, J, G = math.pi * d**2 / 4, math.pi * d**4 / 64, math.pi * d**4 / 32, E / 2.6
    assert k.axial == pytest.approx(math.sqrt(E * f.contact_modulus) * A / L0)  # the paper's bar: E_c lambda²
    assert k.shear == pytest.approx(12 * E * I / L0**3)
    assert k.twist == pytest.approx(G * J / L0)
    assert k.bending == pytest.approx(E * I / L0)


def test_particle_has_no_bonds():
    with pytest.raises(ValueError):
        BondStiffness.for_fiber(Fiber(spheres=1, length=1.6e-3))


def test_central_load_formula_and_its_inverse():
    F, L, E, I = 1e-4, 0.0134, 3.7e6, second_moment(1.6e-3)
    w = simply_supported_deflection(F, L, L / 2, E, I)
    assert w == pytest.approx(F * L**3 / (48 * E * I))
    assert modulus_from_deflection(w, F, L, L / 2, I) == pytest.approx(E)


def test_split_load_tends_to_central_load():
    F, L, E, I = 1e-4, 0.0134, 3.7e6, second_moment(1.6e-3)
    near = simply_supported_deflection(F, L, L / 2 * (1 - 1e-7), E, I)
    assert near == pytest.approx(F * L**3 / (48 * E * I), rel=1e-6)
    a = L / 4  # two loads F/2 at quarter span: w(a) = P a^2 (3L - 4a) / (6EI)
    assert simply_supported_deflection(F, L, a, E, I) == pytest.approx(F / 2 * a * a * (3 * L - 4 * a) / (6 * E * I))


def _chain(n=4, spacing=1e-3):
    x = np.column_stack([np.arange(n) * spacing, np.zeros(n), np.zeros(n)])
    quat = np.tile([1.0, 0, 0, 0], (n, 1))
    pairs = np.column_stack([np.arange(n - 1), np.arange(1, n)])
    r0 = x[pairs[:, 0]] - x[pairs[:, 1]]
    k = BondStiffness(axial=10.0, shear=7.0, twist=3e-4, bending=5e-4, rest_length=spacing)
    return x, quat, pairs, r0, k


def _quat(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])


def test_bond_energy_is_zero_at_rest_and_under_rigid_motion():
    x, quat, pairs, r0, k = _chain()
    assert bond_energy(x, quat, pairs, r0, k) == 0.0
    q = _quat([0.3, -1.0, 0.7], 1.1)
    w, v = q[0], q[1:]
    rotated = x + 2 * w * np.cross(v, x) + 2 * np.cross(v, np.cross(v, x))  # rotate every point by q
    assert bond_energy(rotated + 0.5, np.tile(q, (len(x), 1)), pairs, r0, k) == pytest.approx(0.0, abs=1e-18)


def test_bond_energy_of_each_mode():
    x, quat, pairs, r0, k = _chain(n=2)
    stretched = x.copy()
    stretched[1, 0] += 1e-5
    assert bond_energy(stretched, quat, pairs, r0, k) == pytest.approx(0.5 * k.axial * 1e-10)
    twisted = quat.copy()
    twisted[1] = _quat([1, 0, 0], 0.01)
    assert bond_energy(x, twisted, pairs, r0, k) == pytest.approx(0.5 * k.twist * 1e-4)
    # bend by rotating sphere 1 about z by theta: bending theta plus a shear offset L0 theta/2
    theta = 0.002
    bent = quat.copy()
    bent[1] = _quat([0, 0, 1], theta)
    expected = 0.5 * k.bending * theta**2 + 0.5 * k.shear * (k.rest_length * theta / 2) ** 2
    assert bond_energy(x, bent, pairs, r0, k) == pytest.approx(expected, rel=1e-4)
