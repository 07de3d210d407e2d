"""fiberdesign.surrogate: sampling plans, campaigns, datasets and the bridging classifier.

``fiberdesign.surrogate.BridgingClassifier`` (scikit-learn estimator with Table 3 monotone
constraints), ``fiberdesign.surrogate.SamplingPlan``, ``fiberdesign.surrogate.run_campaign``,
``fiberdesign.surrogate.build_dataset``, ``fiberdesign.surrogate.load_model``, ``fiberdesign.surrogate.envelope``,
``fiberdesign.surrogate.check_design``. Attributes load their module on first use, so
``import fiberdesign.surrogate`` stays cheap (scikit-learn loads only when a model does).
"""

_EXPORTS = {
    "BridgingClassifier": "classifier", "SamplingPlan": "plan", "run_campaign": "campaign",
    "build_dataset": "dataset", "load_model": "model", "Surrogate": "model", "envelope": "envelope",
    "check_design": "envelope", "train": "training", "VARIABLES": "variables",
}
__all__ = list(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        import importlib

        return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module 'fiberdesign.surrogate' has no attribute {name!r}")
