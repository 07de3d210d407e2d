"""The ``fiberdesign/fluid`` LAMMPS fix: its C++ source, its build (:mod:`.build`) and, once installed, the
compiled plugin beside them (``fiberdesign_fluid.so``, built by ``pip install``)."""
