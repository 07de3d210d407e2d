"""LAMMPS templates are plain, commented LAMMPS script; fiber geometry helpers."""

import numpy as np
import pytest

from fiberdesign import Fiber
from fiberdesign.engine import bond_variables, template_text, template_variables
from fiberdesign.fibers import aligned_lattice, molecule_text, rotation_to, sphere_offsets
from fiberdesign.mechanics import BondStiffness

TEMPLATES = ["system.lmp", "fiber_bonds.lmp", "contacts.lmp", "pipe_walls.lmp", "integrate.lmp", "hook.lmp",
             "bending_test.lmp"]


@pytest.mark.parametrize("name", TEMPLATES)
def test_template_documents_every_variable(name):
    text = template_text(name)
    header = "\n".join(line for line in text.splitlines() if line.startswith("#"))
    assert text.startswith("# fiberdesign:")
    for var in template_variables(name):
        assert var in header, f"{name}: ${{{var}}} is not described in the header comment"


def test_bond_template_gets_all_its_variables():
    k = BondStiffness.for_fiber(Fiber())
    values = bond_variables(k, 0.5)
    assert set(values) == template_variables("fiber_bonds.lmp")
    assert values["fr_c"] == pytest.approx(k.axial * 0.5 * k.rest_length)


def test_molecule_file_is_a_straight_chain():
    f = Fiber(spheres=5)
    text = molecule_text(f)
    assert "5 atoms" in text and "4 bonds" in text
    offsets = sphere_offsets(f)
    assert offsets[-1] - offsets[0] == pytest.approx(f.length - f.diameter)
    assert offsets.mean() == pytest.approx(0.0, abs=1e-15)


@pytest.mark.parametrize("direction", [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0.3, -0.2, 0.9]])
def test_rotation_takes_x_onto_direction(direction):
    angle, axis = rotation_to(direction)
    theta = np.radians(angle)
    ex = np.array([1.0, 0, 0])
    rotated = ex * np.cos(theta) + np.cross(axis, ex) * np.sin(theta) + axis * np.dot(axis, ex) * (1 - np.cos(theta))
    d = np.asarray(direction, float)
    assert np.allclose(rotated, d / np.linalg.norm(d))


def test_aligned_lattice_keeps_fibers_apart_and_inside():
    f = Fiber(spheres=25)
    centres = aligned_lattice(f, 400, radius=0.0127, x_range=(0.0, 0.1))
    assert len(centres) == 400
    assert np.all(np.hypot(centres[:, 1], centres[:, 2]) + f.diameter / 2 <= 0.0127)
    same_layer = np.isclose(centres[:, None, 0], centres[None, :, 0])
    dist = np.hypot(centres[:, None, 1] - centres[None, :, 1], centres[:, None, 2] - centres[None, :, 2])
    dist[~same_layer | np.eye(400, dtype=bool)] = np.inf
    assert dist.min() >= f.diameter
    with pytest.raises(ValueError, match="do not fit"):
        aligned_lattice(f, 5000, radius=0.0127, x_range=(0.0, 0.1))
