"""The one boundary every value crosses (units.to_si, scene checks, design points) and the model-file rule.

Reference for the rule on model files: docs/input_and_output.md, "Model files" (the .skops is the record; a card copy or a
fast table beside it that does not belong to it is refused).
"""

import json
import math
import shutil
import time

import numpy as np
import pytest

from fiberdesign import InputError, Scene
from fiberdesign.errors import short_repr
from fiberdesign.scene import read_toml
from fiberdesign.units import to_si


@pytest.mark.parametrize("text", ["9**9**9 m", "2**64**2 m", "(m)**99999", "10**400 m", "1 m**99", "m^^2",
                                  "1 m ** 3 ** 4", "9" * 101])
def test_unit_text_that_pint_would_evaluate_at_length_is_refused_at_once(text):
    start = time.perf_counter()
    with pytest.raises(InputError, match=r"^X\.y must be a "):
        to_si(text, "length", "X.y")
    assert time.perf_counter() - start < 1.0  # refused by reading, not by evaluating


@pytest.mark.parametrize("text, kind, si", [("1 kg/m**3", "density", 1.0), ("2 kg*m^-3", "density", 2.0),
                                             ("3 m ** 2 / m", "length", 3.0), ("60 cP", "viscosity", 0.06)])
def test_powers_of_unit_names_are_still_read(text, kind, si):
    assert to_si(text, kind, "X.y") == pytest.approx(si)


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, "nan m", "inf m", "1e999 m", [1.0], {"a": 1},
                                   None, True])
def test_only_finite_numbers_and_quantities_cross(value):
    with pytest.raises(InputError, match=r"^X\.y must be a "):
        to_si(value, "length", "X.y")


def test_a_value_in_an_error_is_cut_short_however_deep_or_long():
    deep = []
    for _ in range(100_000):
        deep = [deep]
    assert len(short_repr(deep)) < 100 and len(short_repr("x" * 10**6)) < 100
    message = str(InputError("A.b", "a number", deep))
    assert "\n" not in message and len(message) < 150


@pytest.mark.parametrize("content, expected", [
    (b"seed = 1\n\xff\xfe", "scene file must be a UTF-8 text file"),
    (b"a = " + b"[" * 5000 + b"]" * 5000 + b"\n", "must be TOML nested no deeper"),
    (b"[fiber]\nlength = " + b"{a=" * 3000 + b"1" + b"}" * 3000 + b"\n", "must be TOML nested no deeper"),
    (b"x" * (2 << 20), "must be a TOML file of at most"),
    (b"[fiber\n", "must be valid TOML"),
])
def test_scene_files_that_are_not_readable_toml_get_one_clear_error(tmp_path, content, expected):
    path = tmp_path / "scene.toml"
    path.write_bytes(content)
    with pytest.raises(InputError, match=expected):
        Scene.from_toml(path)


def test_a_folder_or_a_missing_file_given_as_a_scene(tmp_path):
    with pytest.raises(InputError, match="scene file must be a file, not a folder"):
        read_toml(tmp_path, "scene file")
    with pytest.raises(InputError, match="scene file must be an existing file"):
        read_toml(tmp_path / "none.toml", "scene file")


@pytest.mark.parametrize("part, name, value, expected", [
    ("fiber", "length", 1e308, r"Fiber\.length must be at most 1000 m"),
    ("fluid", "viscosity", 1e-300, r"Fluid\.viscosity must be at least 1e-07 Pa\*s"),
    ("fiber", "youngs_modulus", "1e20 Pa", r"Fiber\.youngs_modulus must be at most 1e\+13 Pa"),
    ("operation", "mass_flow_rate", "0 kg/s", r"Operation\.mass_flow_rate must be a finite number > 0"),
    ("fiber", "length", [[[0.015]]], r"Fiber\.length must be a number or a quantity in m"),
])
def test_scene_values_outside_the_physical_range_are_refused(part, name, value, expected):
    with pytest.raises(InputError, match=expected):
        Scene.from_dict({part: {name: value}})


# ----------------------------------------------------------------------------- design points

@pytest.fixture(scope="module")
def shipped_copy(tmp_path_factory):
    """The shipped model, its card copy and its fast table, copied where a test may tamper with them."""
    from fiberdesign.surrogate.model import card_path, default_model_path
    from fiberdesign.surrogate.table import table_path

    folder = tmp_path_factory.mktemp("model")
    source = default_model_path()
    for path in (source, card_path(source), table_path(source)):
        shutil.copy(path, folder / path.name)
    return folder / source.name


def fresh(shipped_copy, tmp_path):
    from fiberdesign.surrogate.model import card_path
    from fiberdesign.surrogate.table import table_path

    for path in (shipped_copy, card_path(shipped_copy), table_path(shipped_copy)):
        shutil.copy(path, tmp_path / path.name)
    return tmp_path / shipped_copy.name


@pytest.mark.parametrize("values, expected", [
    ({"loading": math.nan}, r"^loading must be a finite number"),
    ({"rate": 0.0}, r"^rate must be a finite number > 0; got '0 kg/s'"),
    ({"viscosity": math.inf}, r"^viscosity must be a finite number"),
    ({"loading": 2000.0}, r"^loading must be < 806\.4 kg/m\^3, the random packing limit"),
    ({"restriction_diameter": 0.0}, r"^restriction_diameter must be a finite number > 0"),
    ({"fiber_length": 0.05}, r"Numerics\.upstream_length must be >= Fiber\.length .*in the model.s base scene "
                             r"with fiber_length 50 mm"),
    ({"loading": "12 g/L"}, r"^loading must be a number in kg/m\*\*3 \(SI\)"),
])
def test_a_design_point_is_validated_against_the_base_scene_before_any_probability(shipped_copy, values, expected):
    from fiberdesign.surrogate.envelope import check_design
    from fiberdesign.surrogate.model import resolve_fast

    table = resolve_fast(shipped_copy)
    with pytest.raises(InputError, match=expected):
        check_design(table, values)


def test_the_probability_code_never_sees_nan_zero_or_infinity(shipped_copy):
    from fiberdesign.surrogate.model import load_model, resolve_fast

    for model in (resolve_fast(shipped_copy), load_model(shipped_copy)):
        for bad in (np.nan, 0.0, np.inf, -1.0):
            with pytest.raises(InputError, match="^rate must be finite values > 0"):
                model.probability({"rate": np.array([1.0, bad])})


def test_envelope_grids_are_bounded(shipped_copy):
    from fiberdesign.surrogate.envelope import MAX_GRID, envelope
    from fiberdesign.surrogate.model import resolve_fast

    table = resolve_fast(shipped_copy)
    for n in (1, MAX_GRID + 1, 10**8, 2.5, True):
        with pytest.raises(InputError, match=rf"^--n must be a whole number in \[2, {MAX_GRID}\]"):
            envelope(table, "loading", "rate", {"viscosity": 0.06}, n=n)


# ----------------------------------------------------------------------------- the model-file rule

def test_a_card_copy_that_differs_from_the_record_is_refused_by_every_path(shipped_copy, tmp_path):
    from fiberdesign.surrogate.model import card_path, load_model, resolve_fast

    model_path = fresh(shipped_copy, tmp_path)
    card = json.loads(card_path(model_path).read_text())
    runs = card["runs"]  # the record's own count, which the copy's forged one may not replace
    card["training_data_sha256"] = "0" * 64
    card["runs"] = 1
    card["versions"]["scikit-learn"] = "0.1.0"
    card_path(model_path).write_text(json.dumps(card))
    expected = (r"model card .*bridging_model\.card\.json must be a copy of the card inside the model; got 'a card "
                r"that differs in runs, training_data_sha256, versions' \(the record is the card inside")
    for load in (load_model, resolve_fast, lambda p: resolve_fast(p, exact=True)):
        with pytest.raises(InputError, match=expected):
            load(model_path)
    card_path(model_path).write_text("{not json")
    with pytest.raises(InputError, match="must be the JSON copy of the card inside the model; got 'unreadable'"):
        load_model(model_path)
    card_path(model_path).unlink()  # no copy: the record inside the model is enough
    assert load_model(model_path).card["runs"] == runs > 1
    assert resolve_fast(model_path).card["runs"] == runs


def test_a_table_that_is_not_this_models_is_refused_and_exact_answers_without_it(shipped_copy, tmp_path):
    from fiberdesign.surrogate.model import Surrogate, resolve_fast
    from fiberdesign.surrogate.table import load_table, table_path

    model_path = fresh(shipped_copy, tmp_path)
    table = load_table(table_path(model_path))
    table.grid = table.grid * np.nan  # a damaged grid with the right hash
    table.save(table_path(model_path))
    with pytest.raises(InputError, match=r"must be finite probabilities in \[0, 1\] \(or their cloglog\) on its nodes"):
        resolve_fast(model_path)
    table_path(model_path).write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(InputError, match=r"must be a fiberdesign probability table \(\.npz\); got 'unreadable'"):
        resolve_fast(model_path)
    assert isinstance(resolve_fast(model_path, exact=True), Surrogate)
    table_path(model_path).unlink()  # no table: the exact model answers, with a note
    assert isinstance(resolve_fast(model_path), Surrogate)


def test_seeds_and_counts_are_bounded():
    """LAMMPS takes 32-bit seeds (the engine adds small offsets); a count of 400 digits is no count."""
    from fiberdesign.scene import MAX_SEED

    assert Scene(seed=MAX_SEED).seed == MAX_SEED
    with pytest.raises(InputError, match=rf"^Scene\.seed must be an integer in \[0, {MAX_SEED}\]"):
        Scene.from_dict({"seed": MAX_SEED + 1})
    with pytest.raises(InputError, match=r"^Fiber\.spheres must be an integer in \[1, 1000000\]"):
        Scene.from_dict({"fiber": {"spheres": 10**400}})
