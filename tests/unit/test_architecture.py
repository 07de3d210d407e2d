"""The package's import graph follows its layers: no cycle, no upward import, no private across modules; and
its functions stay small: none over 60 lines, no call to another module's function with more than 8
positional arguments (a positional list that long makes the order the contract).

Layers (docs/architecture.md), each allowed to import only the layers named for it:

* core: errors, version, provenance, units, groups, drag, scene, outcome, outputs, figures (nothing above);
* design: the design variables and their dimensionless features (core);
* flow: fiberdesign.flowfield (core);
* dem: the LAMMPS engine, its forces, a run (core, flow);
* dataset: run folders read as a table (core, design);
* campaign: plans and batches of runs (core, design, flow, dem, dataset);
* surrogate: the bridging model (core, design, dataset): it never imports the engine or a solver;
* api: the package's top level and the command line (any).

Every import counts, at module level or inside a function (a function-level import is still a dependency; it
only defers the cost).
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]
FOLDERS = {"fiberdesign": ROOT / "fiberdesign", "fiberdesign.flowfield": ROOT / "flowfield",
           "fiberdesign.surrogate": ROOT / "surrogate"}

LAYERS = {
    "core": {"errors", "version", "provenance", "units", "groups", "drag", "scene", "outcome", "outputs", "figures"},
    "design": {"surrogate.variables", "surrogate.features"},
    "flow": {"flowfield", "flowfield.api", "flowfield.field", "flowfield.grid", "flowfield.plot",
             "flowfield.sampling", "flowfield.solver"},
    "dem": {"runtime", "mechanics", "fibers", "timestep", "stability", "engine", "hydrodynamics", "flocculation",
            "coupling", "two_way", "injection", "observers", "plots", "run", "calibration", "jeffery", "cost",
            "forces", "provider", "plugin", "clogging"},
    "dataset": {"surrogate.dataset"},
    "campaign": {"batch", "surrogate.campaign", "surrogate.plan"},
    "surrogate": {"surrogate", "surrogate.classifier", "surrogate.model", "surrogate.table", "surrogate.training",
                  "surrogate.envelope", "surrogate.sensitivity", "surrogate.stage"},
    "api": {"", "__main__", "cli", "surrogate.cli", "surrogate.adaptive"},
}
ALLOWED = {
    "core": {"core"},
    "design": {"core", "design"},
    "flow": {"core", "flow"},
    "dem": {"core", "flow", "dem"},
    "dataset": {"core", "design", "dataset"},
    "campaign": {"core", "design", "flow", "dem", "dataset", "campaign"},
    "surrogate": {"core", "design", "dataset", "surrogate"},
    "api": set(LAYERS),
}
# privates still imported across modules, each with the part of the redesign that removes it; the test fails
# when one is gone too (strike it here)
KNOWN_PRIVATES: dict = {}


def modules() -> dict[str, Path]:
    """Short name (without 'fiberdesign.'; '' for the package itself) -> source file."""
    found = {}
    for package, folder in FOLDERS.items():
        for path in folder.glob("*.py"):
            name = package if path.stem == "__init__" else f"{package}.{path.stem}"
            found[name.removeprefix("fiberdesign").removeprefix(".")] = path
    return found


def imports(name: str, path: Path, known: dict) -> list[tuple[str, str]]:
    """(imported module, imported name) pairs of one module, internal modules only."""
    package = ("fiberdesign." + name if name else "fiberdesign") if path.name == "__init__.py" else \
        ("fiberdesign." + name).rsplit(".", 1)[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [(alias.name, "") for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = ".".join(base[: len(base) - node.level + 1])
                source = base + ("." + node.module if node.module else "")
            else:
                source = node.module or ""
            targets = []
            for alias in node.names:  # "from a import b": module a.b if it is one, else name b of module a
                full = f"{source}.{alias.name}"
                targets.append((full, "") if full.removeprefix("fiberdesign.") in known else (source, alias.name))
        else:
            continue
        for module, item in targets:
            if module == "fiberdesign" or module.startswith("fiberdesign."):
                short = module.removeprefix("fiberdesign").removeprefix(".")
                if short in known and short != name:
                    out.append((short, item))
    return out


def layer_of(name: str) -> str:
    return next(layer for layer, members in LAYERS.items() if name in members)


def test_every_module_has_a_layer():
    unplaced = sorted(set(modules()) - set().union(*LAYERS.values()))
    gone = sorted(set().union(*LAYERS.values()) - set(modules()))
    assert not unplaced and not gone, f"place in LAYERS: {unplaced}; no longer a module: {gone}"


def test_no_upward_import():
    known = modules()
    upward = [f"{name} ({layer_of(name)}) imports {target} ({layer_of(target)})"
              for name, path in known.items() for target, _ in imports(name, path, known)
              if layer_of(target) not in ALLOWED[layer_of(name)]]
    assert not upward, "\n".join(sorted(set(upward)))


def test_no_import_cycle():
    known = modules()
    graph = {name: {target for target, _ in imports(name, path, known)} for name, path in known.items()}
    state, cycles = {}, []

    def visit(node, stack):
        state[node] = "open"
        for nxt in sorted(graph[node]):
            if state.get(nxt) == "open":
                cycles.append(" -> ".join(stack[stack.index(nxt):] + [nxt]))
            elif nxt not in state:
                visit(nxt, stack + [nxt])
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    assert not cycles, "\n".join(cycles)


def test_no_private_name_is_imported_across_modules():
    known = modules()
    found = {(name, f"{target}.{item}") for name, path in known.items() for target, item in imports(name, path, known)
             if item.startswith("_") and not item.startswith("__")}
    assert found - set(KNOWN_PRIVATES) == set(), sorted(found - set(KNOWN_PRIVATES))
    assert set(KNOWN_PRIVATES) <= found, f"gone, strike from KNOWN_PRIVATES: {sorted(set(KNOWN_PRIVATES) - found)}"


@pytest.mark.parametrize("probe", ["fiberdesign.flowfield.api", "fiberdesign.surrogate.classifier"])
def test_the_layer_test_sees_real_imports(probe):
    """The graph is read right: known edges are found (a test that reads nothing would pass the others)."""
    known = modules()
    name = probe.removeprefix("fiberdesign.")
    targets = {t for t, _ in imports(name, known[name], known)}
    assert {"flowfield.api": {"flowfield.field", "groups"}, "surrogate.classifier": {"surrogate.features"}}[name] <= targets


MAX_FUNCTION_LINES = 60  # def line to last line, docstring included
MAX_POSITIONAL = 8
# functions allowed to be longer, each with its reason (none today)
LONG_FUNCTIONS: dict = {}


def functions(path: Path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield node


def test_no_function_is_over_60_lines():
    long = {f"{name}.{f.name}": f.end_lineno - f.lineno + 1 for name, path in modules().items()
            for f in functions(path) if f.end_lineno - f.lineno + 1 > MAX_FUNCTION_LINES}
    assert set(long) <= set(LONG_FUNCTIONS), {k: v for k, v in long.items() if k not in LONG_FUNCTIONS}


def imported_functions(name: str, path: Path, known: dict) -> set[str]:
    """The names a module imports from the package's other modules ("from .x import f")."""
    return {item for _, item in imports(name, path, known) if item}


def long_calls(source: str, names: set[str]) -> list[str]:
    """Calls in ``source`` to one of ``names`` with more than 8 positional arguments or a starred tuple (other
    than a wrapper forwarding its own ``*args``: the package's lazy entry points)."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in names:
            starred = [a for a in node.args if isinstance(a, ast.Starred)]
            forwards = all(isinstance(a.value, ast.Name) and a.value.id == "args" for a in starred)
            if len(node.args) > MAX_POSITIONAL or (starred and not forwards):
                found.append(f"{node.lineno} {node.func.id}: {len(node.args)} positional")
    return found


def test_no_call_across_modules_passes_more_than_8_positional_arguments():
    known = modules()
    found = [f"{name}:{call}" for name, path in known.items()
             for call in long_calls(path.read_text(), {item for _, item in imports(name, path, known) if item})]
    assert not found, "\n".join(found)


def test_the_size_tests_see_long_functions_and_long_calls(tmp_path):
    """A function of 62 lines, a call of 9 positional arguments and one of a starred tuple are found (the
    tests above can fail)."""
    body = "\n".join(f"    x{i} = {i}" for i in range(59))
    source = f"def f(*args):\n{body}\n    g(1, 2, 3, 4, 5, 6, 7, 8, 9)\n    g(*t)\n    g(*args)\n    h(1, 2, 3, 4, 5, 6, 7, 8, 9)\n"
    (tmp_path / "long.py").write_text(source)
    (f,) = functions(tmp_path / "long.py")
    assert f.end_lineno - f.lineno + 1 == 64
    assert [c.split(" ", 1)[1] for c in long_calls(source, {"g"})] == ["g: 9 positional", "g: 1 positional"]


def test_the_build_pins_the_lammps_the_package_runs_with():
    """The plugin is compiled at install against the lammps wheel in the build environment: the same pin."""
    import tomllib

    project = tomllib.loads((Path(__file__).resolve().parents[2] / "pyproject.toml").read_text())
    build = [r for r in project["build-system"]["requires"] if r.startswith("lammps")]
    run = [r for r in project["project"]["dependencies"] if r.startswith("lammps")]
    assert build == run and len(run) == 1 and "==" in run[0]
