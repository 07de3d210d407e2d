"""surrogate: sampling plans, campaign datasets and the bridging classifier (issue "Surrogate").

Not implemented yet: this package is created by the foundation so that the
distribution's layout is fixed.
"""
