"""The dimensionless groups and regime limits, each defined once (fiberdesign.groups; issue 22)."""

import ast
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from fiberdesign import Scene, groups

ROOT = Path(__file__).parents[2]


def test_reynolds_is_rho_u_d_over_mu_in_any_section():
    """Reference: the definition Re = rho U D / mu with U the mean speed Q / (pi D²/4); tolerance 1e-14."""
    scene = Scene()  # Table 4: 1 in pipe, 0.25 in throat, 60 cP, 1 kg/s
    rho, mu, mdot = scene.fluid.density, scene.fluid.viscosity, scene.operation.mass_flow_rate
    for d in (scene.geometry.pipe_diameter, scene.geometry.restriction_diameter):
        u = mdot / rho / (math.pi * d**2 / 4)
        assert groups.mean_speed(mdot, rho, d) == pytest.approx(u, rel=1e-15)
        assert groups.reynolds(mdot, d, mu) == pytest.approx(rho * u * d / mu, rel=1e-14)
    # the throat's is the pipe's times the diameter ratio (4 here): Re = 4 m_dot / (pi D mu)
    assert groups.reynolds(mdot, scene.geometry.restriction_diameter, mu) == pytest.approx(
        4 * groups.reynolds(mdot, scene.geometry.pipe_diameter, mu), rel=1e-14)


def test_groups_take_arrays_as_numbers():
    loadings = np.array([5.0, 10.0, 30.0])
    scene = Scene()
    phi = loadings / scene.fiber.density
    c = scene.fiber.aspect_ratio
    arrays = groups.floc_diameter(scene.fiber.length, phi, c)
    for value, loading in zip(arrays, loadings):
        one = scene.replace(operation__fiber_loading=float(loading))
        assert value == one.floc_diameter  # the scene's property is this function
        assert groups.crowding_number(loading / scene.fiber.density, c) == one.crowding_number


def test_the_answer_limit_is_the_shipped_campaigns():
    """The surrogate answers up to the throat Re that the shipped campaign's plans kept their runs to."""
    for plan in ("plan.toml", "replicates.toml"):
        limit = tomllib.loads((ROOT / "data" / "campaign" / plan).read_text())["plan"]["max_throat_reynolds"]
        assert limit == groups.ANSWER_THROAT_REYNOLDS, plan
    assert groups.TRANSITION_REYNOLDS < groups.ANSWER_THROAT_REYNOLDS < groups.MAX_THROAT_REYNOLDS


def test_no_module_writes_a_regime_limit_of_its_own():
    """Each limit is a name of fiberdesign.groups: its value appears as a literal nowhere else in the package."""
    limits = {groups.TRANSITION_REYNOLDS, groups.ANSWER_THROAT_REYNOLDS, groups.MAX_THROAT_REYNOLDS}
    found = []
    for folder in ("fiberdesign", "flowfield", "surrogate"):
        for path in (ROOT / folder).glob("*.py"):
            if path.name == "groups.py":
                continue
            for node in ast.walk(ast.parse(path.read_text())):
                if (isinstance(node, ast.Constant) and isinstance(node.value, (int, float))
                        and not isinstance(node.value, bool) and float(node.value) in limits):
                    found.append(f"{folder}/{path.name}:{node.lineno} {node.value}")
    assert not found, found
