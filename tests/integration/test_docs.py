"""The documentation: the site builds with no warning, the tutorial notebook runs inside that build, and every
committed result is on the results page (issue 22).

Reference: Sphinx's own warning stream (``-w``), empty; the tutorial's executed outputs in the built page.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]
DOCS = ROOT / "docs"


def result_readmes() -> list[str]:
    return sorted(str(p.relative_to(ROOT)) for group in ("studies/results", "benchmarks/results")
                  for p in (ROOT / group).glob("*/README.md"))


def test_every_results_folder_has_a_readme_and_is_on_the_results_page():
    folders = [p for group in ("studies/results", "benchmarks/results") for p in (ROOT / group).iterdir()
               if p.is_dir()]
    without = sorted(str(p.relative_to(ROOT)) for p in folders if not (p / "README.md").exists())
    assert not without, f"results folders without a README (command, runs, figures): {without}"
    page = (DOCS / "results.md").read_text()
    missing = [r for r in result_readmes() if f"../{r}" not in page]
    assert not missing, f"add to docs/results.md: {missing}"


def test_the_tutorial_is_kept_without_outputs():
    """Its outputs are made by the build, never committed (generated outputs stay out of docs/)."""
    notebook = json.loads((DOCS / "tutorial.ipynb").read_text())
    code = [c for c in notebook["cells"] if c["cell_type"] == "code"]
    assert len(code) >= 6
    assert all(not c["outputs"] and c["execution_count"] is None for c in code)


@pytest.mark.engine
def test_the_docs_build_with_no_warning_and_the_tutorial_runs(tmp_path):
    """``make docs``'s build into a temporary folder: exit 0, an empty warning stream, docs/ unchanged, and the
    tutorial's page holds the outputs of a run, a design check and an envelope."""
    before = sorted(p.relative_to(DOCS) for p in DOCS.rglob("*"))
    warnings = tmp_path / "warnings.txt"
    env = {**__import__("os").environ, "FIBERDESIGN_CACHE": str(tmp_path / "cache")}
    done = subprocess.run([sys.executable, "-m", "sphinx", "-b", "html", "-q", "-w", str(warnings), str(DOCS),
                           str(tmp_path / "html")], capture_output=True, text=True, timeout=1200, env=env)
    assert done.returncode == 0, done.stderr[-3000:]
    assert warnings.read_text() == "", warnings.read_text()[:3000]
    assert sorted(p.relative_to(DOCS) for p in DOCS.rglob("*")) == before, "the build wrote into docs/"
    page = (tmp_path / "html" / "tutorial.html").read_text()
    for shown in ("outcome ", "P(bridge) = ", "boundary.csv", "pressure drop"):
        assert shown in page, f"the tutorial's output lacks {shown!r}"
    assert page.count("<img ") >= 3  # the flow field, the run, the envelope
    for name in ("index", "equations", "results", "surrogate", "architecture"):
        assert (tmp_path / "html" / f"{name}.html").exists()
