"""flowfield: the FiPy flow solver for the pipe with a restriction (issue "Flow field").

Holds the FlowField object (velocity, pressure gradient and vorticity at
particle positions), its on-disk cache and the two-way exchange hooks. Only
its solver module will import ``fipy``. Not implemented yet: this package is
created by the foundation so that the distribution's layout is fixed.
"""
