"""A small fiber job run serially or under mpiexec by test_engine.py.

Twelve fibers, spread along the pipe so that they never touch, bent and turned
by a position-dependent force through the hook; rank 0 writes the global diagnostics.
"""

import json
import sys

import numpy as np

from fiberdesign import Scene
from fiberdesign.engine import Engine, ForceFunction, build_fiber_system


def push(x, v, omega, radius):
    """A force that varies along the pipe, with a damping term, N."""
    f = np.zeros_like(x)
    f[:, 1] = 1e-5 * np.sin(200 * x[:, 0])
    f -= 1e-4 * v
    return f, None


def main(folder, out):
    scene = Scene()
    with Engine(folder) as engine:
        build_fiber_system(engine, scene)
        xs = np.linspace(0.012, 0.10, 12)
        engine.add_fibers(np.column_stack([xs, np.zeros(12), np.zeros(12)]),
                          np.tile([[1.0, 0.3, 0.2]], (12, 1)))
        engine.balance()
        engine.set_force_provider(ForceFunction(push))
        engine.run(3000, chunk=500)
        diag = engine.diagnostics()
        x, v = engine.gather("x"), engine.gather("v")
        if engine.rank == 0:
            with open(out, "w") as fh:
                json.dump(dict(diag, ranks=engine.nranks, x=x.tolist(), v=v.tolist()), fh)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
