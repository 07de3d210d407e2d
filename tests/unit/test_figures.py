"""Plots take ``ax=``, return their Figure and never select a backend or touch pyplot (issue 22)."""

import subprocess
import sys
import textwrap

import numpy as np
import pandas as pd
import pytest

from fiberdesign import Scene
from fiberdesign.figures import figure_and_axes
from fiberdesign.plots import plot_run
from fiberdesign.run import RunResult


def small_run() -> RunResult:
    t = np.linspace(0, 0.2, 5)
    series = pd.DataFrame({"time": t, "fibers_injected": [0, 4, 8, 12, 16], "fibers_passed": [0, 1, 2, 2, 2],
                           "fibers_held": [0, 1, 3, 5, 6], "largest_cluster": [1, 2, 4, 6, 7]})
    return RunResult("permanent", 0.1, 6, series, Scene())


def test_plotting_leaves_the_backend_and_pyplot_alone(tmp_path):
    """In a fresh process with a non-default backend chosen by the user: after a run summary and a sensitivity
    chart are drawn and saved, the backend is the user's and pyplot was never imported."""
    script = textwrap.dedent(f"""
        import sys
        import matplotlib
        matplotlib.use("svg")
        import numpy as np, pandas as pd
        from fiberdesign import Scene
        from fiberdesign.plots import plot_run
        from fiberdesign.run import RunResult
        from fiberdesign.surrogate.sensitivity import Sensitivity, plot_sensitivity
        series = pd.DataFrame({{"time": [0.0, 0.1], "fibers_injected": [0, 4], "fibers_passed": [0, 1],
                                "fibers_held": [0, 3], "largest_cluster": [1, 3]}})
        plot_run(RunResult("none", None, 0, series, Scene()), r"{tmp_path / 'run.png'}")
        table = pd.DataFrame({{"variable": ["loading"], "S1": [0.5], "S1_conf": [0.1], "ST": [0.6],
                               "ST_conf": [0.1], "mean_effect_per_5_percent": [0.02], "table3_sign": [1]}})
        plot_sensitivity(Sensitivity(table, 8, 32, 0.1), r"{tmp_path / 'sobol.png'}")
        assert matplotlib.get_backend() == "svg", matplotlib.get_backend()
        assert "matplotlib.pyplot" not in sys.modules
        print("ok")
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr[-2000:]
    assert (tmp_path / "run.png").stat().st_size > 10_000 and (tmp_path / "sobol.png").stat().st_size > 5_000


def test_a_plot_draws_on_the_callers_axes_and_returns_their_figure():
    from matplotlib.figure import Figure

    fig = Figure()
    axes = fig.subplots(2, 1)
    returned = plot_run(small_run(), ax=axes)
    assert returned is fig
    assert [line.get_label() for line in axes[0].get_lines()][:2] == ["injected", "passed the throat"]
    assert axes[1].get_title().startswith("fibers at the end")
    own = plot_run(small_run())  # no path, no ax: a new Figure, nothing written
    assert isinstance(own, Figure) and own is not fig and len(own.axes) == 2


def test_the_wrong_number_of_axes_is_named():
    from matplotlib.figure import Figure

    with pytest.raises(ValueError, match="this plot draws 2 panel"):
        figure_and_axes(Figure().subplots(1, 3), figsize=(4, 4), nrows=2)
    fig, ax = figure_and_axes(None, figsize=(4, 3))
    assert ax.figure is fig and tuple(fig.get_size_inches()) == (4, 3)


def test_the_flow_plot_draws_on_three_given_axes():
    """plot_field on a caller's three Axes: the field's wall lines on the first, the centreline profiles on the
    others, the caller's figure returned (a Poiseuille-like field made here, no solve)."""
    from matplotlib.figure import Figure

    from fiberdesign.flowfield.field import FlowField

    xi_faces, z_faces = np.linspace(0, 1, 9), np.linspace(0, 0.1, 21)
    xi, z = 0.5 * (xi_faces[1:] + xi_faces[:-1]), 0.5 * (z_faces[1:] + z_faces[:-1])
    wall = np.full(z.size, 0.01)
    uz = np.tile(2 * (1 - xi**2), (z.size, 1))
    p = np.tile((0.1 - z)[:, None] * 1e3, (1, xi.size))
    field = FlowField(xi=xi, z=z, xi_faces=xi_faces, z_faces=z_faces, ur=np.zeros_like(uz), uz=uz, p=p,
                      wall=wall, metadata={})
    fig = Figure()
    axes = fig.subplots(1, 3)
    from fiberdesign.flowfield.plot import plot_field

    assert plot_field(field, ax=axes) is fig
    assert len(axes[0].get_lines()) == 2  # the two wall lines
    centre = axes[1].get_lines()[0].get_ydata()
    assert 1.8 < centre.max() <= 2.0  # the centreline speed of the made field
    assert axes[2].get_ylabel() == "centreline pressure (kPa)"
