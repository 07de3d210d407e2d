"""Fiber-particle blends (issue 24, part 3): a scene of several species, injected together, counted apart,
the plug's make-up reported; the compiled fix gives each species its own weight and pressure terms."""

import json
import os

import numpy as np
import pytest

from fiberdesign import InputError, Scene
from fiberdesign.batch import scene_key
from fiberdesign.cli import main
from fiberdesign.scene import Particles

pytestmark = pytest.mark.engine

BLEND = Scene(particles=(Particles(diameter="2 mm", density=2650.0, share=0.4),
                         Particles(diameter="1 mm", share=0.2))).replace(operation__injection_time=0.02,
                                                                         numerics__preset="fast")


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    if os.environ.get("FIBERDESIGN_TEST_OWN_CACHE") != "1":
        monkeypatch.setenv("FIBERDESIGN_CACHE", str(tmp_path / "cache"))


def test_a_blend_reads_and_writes_its_species_and_a_scene_without_them_keeps_its_key(tmp_path):
    assert Scene.from_toml(BLEND.to_toml(tmp_path / "blend.toml")) == BLEND
    (tmp_path / "hand.toml").write_text('[[particles]]\ndiameter = "2 mm"\ndensity = "2650 kg/m^3"\nshare = 0.4\n\n'
                                        '[[particles]]\ndiameter = "1 mm"\nshare = 0.2\n')
    assert Scene.from_toml(tmp_path / "hand.toml").particles == BLEND.particles
    assert [name for name, _, _ in BLEND.bodies()] == ["fiber", "particles_1", "particles_2"]
    assert BLEND.fiber_share == pytest.approx(0.4)
    assert sum(share for _, _, share in BLEND.bodies()) == pytest.approx(1.0)
    plain = Scene()
    assert "particles" not in plain.to_dict() and scene_key(plain) == scene_key(Scene.from_dict(plain.to_dict()))
    all_particles = Scene(particles=(Particles(share=1.0),))
    assert [name for name, _, _ in all_particles.bodies()] == ["particles_1"]
    assert all_particles.fiber_injection_rate == 0


@pytest.mark.parametrize("change, where", [
    (lambda s: s.replace(particles=(Particles(share=0.7), Particles(share=0.4))), "Scene.particles.share"),
    (lambda s: s.replace(particles=(Particles(diameter="7 mm"),)), r"Scene.particles\[0\].diameter"),
    (lambda s: s.replace(particles=(Particles(),), operation__injection_mode="flocs"), "Operation.injection_mode"),
    (lambda s: s.replace(particles=(Particles(),), numerics__coupling="two-way"), "Numerics.coupling"),
    (lambda s: s.replace(particles=(Particles(share=1.2),)), "Particles.share"),
])
def test_a_blend_that_cannot_run_is_refused_naming_its_field(change, where):
    with pytest.raises(InputError, match=where):
        change(Scene())


def test_a_blend_runs_and_counts_each_species_from_the_cli(tmp_path, capsys):
    path = BLEND.to_toml(tmp_path / "blend.toml")
    # to the end: a run decided at the end of injection stops before the bodies due in its last interval
    assert main(["run", str(path), "--out", str(tmp_path / "run"), "--json", "--no-early-stop"]) == 0
    out = json.loads(capsys.readouterr().out)
    record = json.loads((tmp_path / "run" / "result.json").read_text())
    species = record["metadata"]["species"]
    assert set(species) == {"fiber", "particles_1", "particles_2"}
    for name, body, share in BLEND.bodies():  # each species at its own rate: share x loading x Q / its mass
        assert species[name]["injected"] == int(BLEND.injection_rate(body, share) * 0.02 + 1e-9)
        assert species[name]["share"] == pytest.approx(share)
    assert sum(s["injected"] for s in species.values()) == out["fibers_injected"]
    assert sum(s["passed"] for s in species.values()) == out["fibers_passed"] == out["fibers_injected"]
    assert all(s["in_plug"] == 0 for s in species.values())  # 20 ms of a dilute stream: nothing held


def test_the_fix_gives_each_species_its_own_weight_and_pressure_terms():
    """Atoms of type 2 and 3 (two particle species) beside type 1 (the fiber's spheres): the fix's forces equal
    the kernels' computed for each species apart with its own terms (species_fluid_terms), to 1e-12."""
    from fiberdesign import flowfield
    from fiberdesign.forces import one_way_step, plain
    from fiberdesign.plugin import FluidFix
    from fiberdesign.provider import forces_for
    from fiberdesign.runtime import lammps_module

    scene = BLEND.replace(operation__gravity="upward-flow")  # weight along the flow: the density shows
    flow = flowfield.solve(scene.geometry, scene.fluid, scene.operation.mass_flow_rate, resolution=0.5)
    provider = forces_for(scene, flow)
    assert set(provider.species_terms) == {2, 3}
    n, rng, g = 300, np.random.default_rng(5), scene.geometry
    types = rng.integers(1, 4, n)
    radius = np.array([{1: scene.fiber.diameter, 2: 2e-3, 3: 1e-3}[t] / 2 for t in types])
    x = np.column_stack([rng.uniform(scene.domain_start, g.length, n), np.zeros(n), np.zeros(n)])
    r, theta = g.restriction_diameter / 2 * np.sqrt(rng.uniform(0, 1, n)), rng.uniform(0, 2 * np.pi, n)
    x[:, 1], x[:, 2] = r * np.cos(theta), r * np.sin(theta)
    v, omega = rng.normal(size=(n, 3)) * 0.5, rng.normal(size=(n, 3)) * 50.0
    lmp = lammps_module().lammps(cmdargs=["-nocite", "-log", "none", "-screen", "none"])
    try:
        lmp.commands_list(["units si", "atom_style sphere", "atom_modify map array", "boundary f f f",
                           f"region box block {scene.domain_start - 0.02} {g.length + 0.05} -0.02 0.02 -0.02 0.02",
                           "create_box 3 box", f"create_atoms 1 random {n} 7 box", "pair_style zero 0.001",
                           "pair_coeff * *"])
        fix = FluidFix(lmp)
        fix.set_field(provider.compiled_jet)
        fix.set_terms(provider.terms)
        for atom_type, terms in provider.species_terms.items():
            fix.set_species_terms(atom_type, terms)
        order = np.argsort(lmp.numpy.extract_atom("id")[:n])
        lmp.numpy.extract_atom("type")[:n][order] = types
        lmp.numpy.extract_atom("radius")[:n][order] = radius
        lmp.numpy.extract_atom("x")[:n][order] = x
        lmp.numpy.extract_atom("v")[:n][order] = v
        lmp.numpy.extract_atom("omega")[:n][order] = omega
        lmp.command("run 0 post no")
        order = np.argsort(lmp.numpy.extract_atom("id")[:n])
        got = np.array(lmp.numpy.extract_atom("f")[:n][order])
    finally:
        lmp.close()
    want = np.zeros((n, 3))
    for atom_type in (1, 2, 3):
        mine = types == atom_type
        terms = provider.plain_terms if atom_type == 1 else plain(provider.species_terms[atom_type])
        force, torque = np.zeros((mine.sum(), 3)), np.zeros((mine.sum(), 3))
        one_way_step((x[mine], v[mine], omega[mine], radius[mine]), provider.compiled_jet, terms,
                     provider.work(int(mine.sum())), (force, torque, 1.0))
        want[mine] = force
    shared = np.zeros((n, 3))  # the same spheres all given the fiber's terms: the test would see it wrong
    one_way_step((x, v, omega, radius), provider.compiled_jet, provider.plain_terms, provider.work(n),
                 (shared, np.zeros((n, 3)), 1.0))
    assert np.abs(shared - want).max() > 1e-3 * np.abs(want).max()
    assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max()
