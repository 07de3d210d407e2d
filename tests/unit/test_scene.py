"""Scene model: defaults (paper Table 4 and Table 1), units, validation, TOML round trip."""

import math
import warnings

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fiberdesign import Fiber, Fluid, Geometry, InputError, Numerics, Operation, Scene
from fiberdesign.scene import MAX_SEED, FiberModelWarning


def test_defaults_are_the_papers_table_4_and_table_1():
    s = Scene()
    assert s.fluid.density == 923.0 and s.fluid.viscosity == pytest.approx(0.060)
    assert s.operation.mass_flow_rate == 1.0
    assert s.operation.fiber_loading == pytest.approx(17.0)  # 17 g/L = 17 kg/m^3
    assert s.fiber.density == 1400.0  # the paper's "1.4 g/L" is g/cm^3
    assert s.fiber.length == pytest.approx(0.015) and s.fiber.diameter == pytest.approx(1.6e-3)
    assert s.fiber.youngs_modulus == pytest.approx(3.7e6)
    assert s.geometry.pipe_diameter == pytest.approx(0.0254)
    assert s.geometry.restriction_diameter == pytest.approx(0.00635)
    assert s.geometry.length == pytest.approx(5.5 * 0.0254)
    # Table 1
    assert (s.fiber.friction, s.fiber.wall_friction) == (0.61, 0.35)
    assert (s.fiber.restitution, s.fiber.wall_restitution) == (0.5, 0.01)
    assert s.fiber.poisson_ratio == 0.35
    assert s.fiber.contact_modulus == pytest.approx(100e6)


@pytest.mark.parametrize("cls, field, text, si", [
    (Fluid, "viscosity", "60 cP", 0.06),
    (Operation, "fiber_loading", "15 g/L", 15.0),
    (Operation, "mass_flow_rate", "1 kg/s", 1.0),
    (Geometry, "restriction_diameter", "0.25 in", 0.00635),
    (Fiber, "youngs_modulus", "3.7 MPa", 3.7e6),
    (Fiber, "density", "1.4 g/cm**3", 1400.0),
])
def test_field_units_are_converted_to_si(cls, field, text, si):
    assert getattr(cls(**{field: text}), field) == pytest.approx(si, rel=1e-12)


def test_wrong_dimension_names_field_and_value():
    with pytest.raises(InputError, match=r"Fluid\.viscosity must be a quantity convertible to Pa\*s; got '60 kg/s'"):
        Fluid(viscosity="60 kg/s")


@pytest.mark.parametrize("make, where", [
    (lambda: Fluid(viscosity=float("nan")), "Fluid.viscosity"),
    (lambda: Fluid(viscosity=-1.0), "Fluid.viscosity"),
    (lambda: Fluid(density=0.0), "Fluid.density"),
    (lambda: Fiber(youngs_modulus=float("inf")), "Fiber.youngs_modulus"),
    (lambda: Fiber(restitution=1.5), "Fiber.restitution"),
    (lambda: Fiber(poisson_ratio=0.5), "Fiber.poisson_ratio"),
    (lambda: Fiber(spheres=0), "Fiber.spheres"),
    (lambda: Fiber(spheres=2.5), "Fiber.spheres"),
    (lambda: Fiber(length=1e-3), "Fiber.length"),
    (lambda: Fiber(spheres=1), "Fiber.length"),
    (lambda: Geometry(restriction_diameter="1 in"), "Geometry.restriction_diameter"),
    (lambda: Geometry(restriction_diameter="2 in"), "Geometry.restriction_diameter"),
    (lambda: Geometry(length="1 cm"), "Geometry.length"),
    (lambda: Operation(injection_mode="sprayed"), "Operation.injection_mode"),
    (lambda: Numerics(coupling="three-way"), "Numerics.coupling"),
    (lambda: Numerics(timestep_safety=0), "Numerics.timestep_safety"),
    (lambda: Numerics(coupling_interval=0), "Numerics.coupling_interval"),
    (lambda: Scene(seed=-1), "Scene.seed"),
    (lambda: Scene(fiber=Fiber(length="20 cm", spheres=200)), "Fiber.length"),
    (lambda: Scene(fiber=Fiber(diameter="7 mm", length="5 cm", spheres=10)), "Fiber.diameter"),
    (lambda: Scene(operation=Operation(fiber_loading="900 g/L")), "Operation.fiber_loading"),
])
def test_bad_values_raise_input_error_naming_the_field(make, where):
    with pytest.raises(InputError) as info:
        make()
    assert str(info.value).startswith(where + " must be ")
    assert "; got " in str(info.value)
    assert isinstance(info.value, ValueError)


def test_one_sphere_fiber_is_a_particle():
    particle = Fiber(spheres=1, length="1.6 mm")
    assert particle.bond_length == 0.0
    assert particle.volume == pytest.approx(math.pi / 6 * 1.6e-3**3)


def test_fiber_mass_is_a_spherocylinder_shared_by_its_spheres():
    f = Fiber()
    d, L = f.diameter, f.length
    assert f.mass == pytest.approx(1400 * (math.pi * d * d / 4 * (L - d) + math.pi * d**3 / 6))
    assert f.sphere_mass * f.spheres == pytest.approx(f.mass)
    assert f.bond_length == pytest.approx((L - d) / (f.spheres - 1))


def test_coarse_chain_warns_that_spheres_can_slip_through():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", FiberModelWarning)
        Fiber(spheres=4)
        Fiber(spheres=10)
    assert [w.category for w in caught] == [FiberModelWarning]


def test_loading_limit_is_the_rod_packing_limit():
    s = Scene()
    assert s.max_fiber_volume_fraction == pytest.approx(5.4 / s.fiber.aspect_ratio)
    Scene(operation=Operation(fiber_loading=0.99 * s.max_fiber_volume_fraction * 1400))


def test_unknown_toml_key_names_the_nearest_valid_one(tmp_path):
    path = tmp_path / "scene.toml"
    path.write_text('[fluid]\nviscocity = "60 cP"\n')
    with pytest.raises(InputError, match=r"Fluid\.viscocity must be a known field \(did you mean 'viscosity'\?\)"):
        Scene.from_toml(path)
    path.write_text('sed = 3\n')
    with pytest.raises(InputError, match=r"did you mean 'seed'"):
        Scene.from_toml(path)


def test_toml_accepts_field_units(tmp_path):
    path = tmp_path / "scene.toml"
    path.write_text('seed = 7\n[fluid]\nviscosity = "1 cP"\n[operation]\nfiber_loading = "12 g/L"\n')
    s = Scene.from_toml(path)
    assert s.fluid.viscosity == pytest.approx(1e-3) and s.operation.fiber_loading == pytest.approx(12)
    assert s.seed == 7


def test_missing_and_malformed_files_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="an existing file"):
        Scene.from_toml(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[fluid\n")
    with pytest.raises(InputError, match="valid TOML"):
        Scene.from_toml(bad)


positive = st.floats(min_value=0.01, max_value=100, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(mu=st.floats(1e-4, 2.0), rate=st.floats(0.01, 5), load=st.floats(0.1, 60), E=st.floats(1e5, 1e9),
       spheres=st.integers(10, 40), safety=st.floats(0.01, 1.0), seed=st.integers(0, MAX_SEED),
       mode=st.sampled_from(["dispersed", "flocs"]), coupling=st.sampled_from(["one-way", "two-way", "auto"]))
def test_toml_round_trip_is_exact(tmp_path_factory, mu, rate, load, E, spheres, safety, seed, mode, coupling):
    s = Scene(fiber=Fiber(youngs_modulus=E, spheres=spheres), fluid=Fluid(viscosity=mu),
              operation=Operation(mass_flow_rate=rate, fiber_loading=load, injection_mode=mode),
              numerics=Numerics(timestep_safety=safety, coupling=coupling), seed=seed)
    path = s.to_toml(tmp_path_factory.mktemp("rt") / "scene.toml")
    assert Scene.from_toml(path) == s


def test_replace_nested_fields_validates():
    s = Scene().replace(fluid__viscosity="1 cP", seed=3)
    assert s.fluid.viscosity == pytest.approx(1e-3) and s.seed == 3
    with pytest.raises(InputError, match="Fluid.viscosity"):
        Scene().replace(fluid__viscosity=-1)
    with pytest.raises(InputError, match=r"Fluid\.visc must be a known field"):
        Scene().replace(fluid__visc=1)


def test_geometry_profile():
    g = Geometry()
    assert g.radius_at(0.0) == pytest.approx(0.0127)
    assert g.radius_at(g.length) == pytest.approx(0.003175)
    mid = g.taper_start + g.taper_length / 2
    assert g.radius_at(mid) == pytest.approx((0.0127 + 0.003175) / 2)
    R, r = 0.0127, 0.003175
    expected = math.pi * R * R * g.taper_start + math.pi * g.taper_length * (R * R + R * r + r * r) / 3 \
        + math.pi * r * r * g.throat_length
    assert g.volume == pytest.approx(expected)


def test_the_shipped_run_folders_keep_the_names_of_their_scenes():
    """A field added to the scene must not rename the runs made before it (batch.LATER_FIELDS): every shipped
    folder's name is still its scene's key (the first 20 of each folder of runs), so that campaigns resume,
    studies share runs and reruns find their stored run."""
    from pathlib import Path

    from fiberdesign.batch import scene_key

    data = Path(__file__).parents[2] / "data"
    folders = [f for root in [data / "campaign" / "runs", *sorted((data / "studies").glob("*/runs"))]
               for f in sorted(root.iterdir())[:20] if (f / "scene.toml").exists()]
    assert len(folders) >= 100
    renamed = [f.name for f in folders if scene_key(Scene.from_toml(f / "scene.toml")) != f.name]
    assert not renamed, f"{len(renamed)} of {len(folders)} shipped runs named otherwise, e.g. {renamed[:3]}"


def test_scene_key_names_equal_scenes_alike_and_different_ones_apart():
    from fiberdesign.batch import scene_key

    base = Scene().replace(operation__fiber_loading=20.0)
    assert scene_key(base.replace(operation__fiber_loading=20.0 * 0.5)) == scene_key(
        Scene().replace(operation__fiber_loading=10.0))
    assert scene_key(Scene().replace(operation__fiber_loading=2 / 3 * 15)) == scene_key(
        Scene().replace(operation__fiber_loading=10.0))  # 10.000000000000002: same run
    assert scene_key(base) != scene_key(base.replace(seed=base.seed + 1))
    assert scene_key(base) != scene_key(base.replace(fluid__viscosity="61 cP"))


def test_fields_added_later_keep_older_scene_names_at_their_default():
    import hashlib
    import json

    from fiberdesign.batch import scene_key

    data = Scene().to_dict()
    del data["operation"]["flocculation_time"]  # a scene written before the fields existed
    del data["fiber"]["stiffness_calibration"]
    del data["numerics"]["coupling_solid_fraction"]
    del data["numerics"]["coupling_tolerance"]
    del data["numerics"]["coupling_resolution"]
    del data["numerics"]["flow_resolution"]
    del data["numerics"]["rotational_inertia"]
    del data["numerics"]["bond_shear_softening"]
    del data["fiber"]["sphere_spacing"]
    text = json.dumps({k: v for k, v in sorted(data.items())}, sort_keys=True)
    assert scene_key(Scene()) == hashlib.sha1(text.encode()).hexdigest()[:12]
    assert scene_key(Scene().replace(numerics__coupling_tolerance=0.1)) != scene_key(Scene())
    assert scene_key(Scene().replace(operation__flocculation_time="3 ms")) != scene_key(Scene())
    assert scene_key(Scene().replace(fiber__stiffness_calibration=2.0)) != scene_key(Scene())
    assert scene_key(Scene().replace(numerics__flow_resolution=0.5)) != scene_key(Scene())
    assert scene_key(Scene().replace(numerics__rotational_inertia=3.0)) != scene_key(Scene())
    assert scene_key(Scene().replace(numerics__bond_shear_softening=0.5)) != scene_key(Scene())


def test_a_preset_fixes_its_knobs_and_names_the_same_run_as_its_values():
    from fiberdesign.batch import scene_key
    from fiberdesign.scene import PRESETS, Numerics

    for name, knobs in PRESETS.items():
        numerics = Numerics(preset=name)
        for knob, value in knobs.items():
            assert getattr(numerics, knob) == value
        custom = Scene(numerics=Numerics(**knobs))
        assert scene_key(Scene(numerics=numerics)) == scene_key(custom)
        assert Scene.from_dict(Scene(numerics=numerics).to_dict()).numerics == numerics  # TOML round trip
    fast = Numerics(preset="fast", coupling="two-way")  # knobs it does not list stay free
    assert fast.coupling == "two-way" and fast.timestep_safety == PRESETS["fast"]["timestep_safety"]
    with pytest.raises(InputError, match=r"Numerics.timestep_safety.*preset 'fast' sets it.*0\.2"):
        Numerics(preset="fast", timestep_safety=0.2)
    with pytest.raises(InputError, match="Numerics.preset.*one of custom, accurate, balanced, fast.*quick"):
        Numerics(preset="quick")
    back = fast.with_preset("accurate")
    assert back.preset == "accurate" and back.coupling == "two-way"
    assert back.drag_interval == PRESETS["accurate"]["drag_interval"]
    assert fast.with_preset("custom").timestep_safety == fast.timestep_safety
    assert scene_key(Scene().replace(numerics=Numerics(preset="fast"))) != scene_key(Scene())


def test_stiffness_calibration_scales_the_bonds_and_the_time_step():
    """The bonds see E x calibration: the same stiffness as a fiber of that modulus, and its time step."""
    from fiberdesign.mechanics import BondStiffness

    calibrated = Fiber(youngs_modulus="3.7 MPa", stiffness_calibration=59.5)
    plain = Fiber(youngs_modulus=3.7e6 * 59.5)
    assert calibrated.bond_modulus == pytest.approx(220.15e6)
    assert BondStiffness.for_fiber(calibrated) == BondStiffness.for_fiber(plain)
    with pytest.raises(InputError, match="Fiber.stiffness_calibration"):
        Fiber(stiffness_calibration=0)


def test_flocculation_zone_must_fit_in_the_simulated_pipe():
    with pytest.raises(InputError, match="Numerics.upstream_length.*pipe_diameter.*0.02"):
        Scene().replace(operation__injection_mode="flocculation-zone", numerics__upstream_length="20 mm")
    Scene().replace(operation__injection_mode="flocculation-zone")  # 30 mm >= 25.4 mm


def test_cli_preset_sets_the_time_step_a_scene_check_reports(tmp_path, capsys):
    import json

    from fiberdesign.cli import main
    from fiberdesign.scene import PRESETS

    path = Scene().to_toml(tmp_path / "scene.toml")
    assert main(["scene", "check", str(path), "--json"]) == 0
    default = json.loads(capsys.readouterr().out)
    assert main(["scene", "check", str(path), "--preset", "fast", "--json"]) == 0
    fast = json.loads(capsys.readouterr().out)
    assert fast["scene"]["numerics"]["preset"] == "fast"
    ratio = PRESETS["fast"]["timestep_safety"] / Scene().numerics.timestep_safety
    assert fast["timestep_s"] == pytest.approx(default["timestep_s"] * ratio, rel=1e-12)
    with pytest.raises(SystemExit):  # argparse refuses an unknown preset, naming the choices
        main(["scene", "check", str(path), "--preset", "quick"])
    assert "invalid choice: 'quick'" in capsys.readouterr().err


def test_a_recorded_scene_reads_as_the_values_it_ran_with_when_a_preset_moves(tmp_path):
    """A run folder's scene.toml names its preset and writes every knob. Read back after the preset moved (issue
    23: fast took rotational_inertia 3, accurate drag every 2), it keeps its written values: neither refused
    (balanced with an inertia of 3) nor silently given the new ones (fast at inertia 1, accurate every step)."""
    from fiberdesign.scene import read_recorded_scene

    old_fast = Scene().replace(numerics__timestep_safety=0.45, numerics__drag_interval=5).to_dict()
    old_fast["numerics"]["preset"] = "fast"  # as a run made before the move recorded it
    balanced_3 = Scene().replace(numerics__timestep_safety=0.3, numerics__drag_interval=5,
                                 numerics__rotational_inertia=3.0).to_dict()
    balanced_3["numerics"]["preset"] = "balanced"
    import tomli_w

    for name, data, knob, value in [("fast", old_fast, "rotational_inertia", 1.0),
                                    ("balanced", balanced_3, "rotational_inertia", 3.0)]:
        path = tmp_path / f"{name}.toml"
        path.write_text(tomli_w.dumps(data))
        numerics = read_recorded_scene(path).numerics
        assert getattr(numerics, knob) == value and numerics.preset == "custom"
    with pytest.raises(InputError, match="rotational_inertia"):  # read as a new scene, the record is refused
        Scene.from_toml(tmp_path / "balanced.toml")
