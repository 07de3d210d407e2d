"""surrogate: sampling plans, campaigns, datasets and the bridging classifier.

``surrogate.BridgingClassifier`` (scikit-learn estimator with Table 3 monotone
constraints), ``surrogate.SamplingPlan``, ``surrogate.run_campaign``,
``surrogate.build_dataset``, ``surrogate.load_model``, ``surrogate.envelope``,
``surrogate.check_design``. Attributes load their module on first use, so
``import surrogate`` stays cheap (scikit-learn loads only when a model does).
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
    raise AttributeError(f"module 'surrogate' has no attribute {name!r}")
