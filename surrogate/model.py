"""A trained surrogate: classifier, its feature set, base scene and card, in one safe file.

:class:`Surrogate` maps design values (SI, by variable name; missing ones take
the base scene's value) to P(bridge). Saved with skops (``.skops``: a zip of
JSON and arrays; loading never runs code from the file): :func:`load_model`
accepts only the types of :data:`ALLOWED_TYPES` beyond what skops trusts by
itself, and refuses, with an :class:`~fiberdesign.errors.InputError` naming the
file, anything corrupt, of another format version, or written by another
scikit-learn minor version (retrain then: ``fiberdesign train``).

Which file is the record: the ``.skops`` file. Its card (training-data hash,
runs, cross-validated scores, feature ranges, versions) is inside it; the
``<name>.card.json`` beside it is a copy for people to read, and the fast
table ``<name>.table.npz`` (:mod:`fiberdesign.surrogate.table`) is derived from it. Both
must agree with the record or the model is refused, naming the file and the
remedy: a card copy that differs in any entry (deleting it is harmless: the
record stays inside the model), a table that is not this model file's.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fiberdesign.errors import InputError

from .features import EXPOSURE_SETS, MODEL_FEATURES, checked_volume, physics_features, pumped_volume

log = logging.getLogger(__name__)

FORMAT_VERSION = 1
# types outside skops' default trust that a fiberdesign model holds
ALLOWED_TYPES = {
    "fiberdesign.surrogate.classifier.BridgingClassifier",
    "fiberdesign.surrogate.classifier.SignConstrainedLogisticRegression",
    "fiberdesign.surrogate.classifier.MonotoneAdditiveLogistic",
    "fiberdesign.surrogate.classifier.MonotonePairwiseLogistic",
    "fiberdesign.surrogate.classifier.MonotoneHazard",
    "fiberdesign.surrogate.classifier.MonotonePairwiseHazard",
    "fiberdesign.surrogate.classifier.GatedPairwiseHazard",
    "sklearn.calibration._CalibratedClassifier",
    "sklearn.calibration._SigmoidCalibration",
    "sklearn._loss.link.Interval",
    "sklearn._loss.link.LogitLink",
    "sklearn._loss.loss.HalfBinomialLoss",
    "sklearn.ensemble._hist_gradient_boosting.binning._BinMapper",
    "sklearn.ensemble._hist_gradient_boosting.predictor.TreePredictor",
    "sklearn.gaussian_process._gpc._BinaryGaussianProcessClassifierLaplace",
    "sklearn.gaussian_process.kernels.ConstantKernel",
    "sklearn.gaussian_process.kernels.Product",
    "sklearn.gaussian_process.kernels.RBF",
    "sklearn.gaussian_process.kernels.Hyperparameter",
    "sklearn.isotonic.IsotonicRegression",
    "sklearn.utils._tags.Tags",
    "builtins.slice",
    "numpy.random._mt19937.MT19937",
    "numpy.random.mtrand.RandomState",
    "numpy.float64",
    "numpy.int64",
    "numpy.dtype",
}


# the estimators a bootstrap refit of a shipped family is made of: stored as JSON (their fitted state), since
# skops reads 200 small estimators one object at a time (about 7 s); only these classes are rebuilt from it
MEMBER_CLASSES = ("BridgingClassifier", "MonotoneHazard", "MonotonePairwiseHazard", "GatedPairwiseHazard",
                  "MonotonePairwiseLogistic",
                  "MonotoneAdditiveLogistic", "SignConstrainedLogisticRegression")


def encode_members(members) -> str | None:
    """The refits' fitted state as JSON, or None when one holds anything but numbers, arrays and the
    estimators of :data:`MEMBER_CLASSES` (then skops stores them)."""
    def encode(obj):
        if isinstance(obj, np.ndarray):
            return {"array": obj.tolist(), "dtype": "object" if obj.dtype == object else str(obj.dtype)}
        if isinstance(obj, np.generic):
            return obj.item()
        if obj is None or isinstance(obj, (bool, int, float, str)):
            return obj
        if isinstance(obj, (list, tuple)):
            return {"list": [encode(v) for v in obj], "tuple": isinstance(obj, tuple)}
        if isinstance(obj, dict):
            return {"dict": {str(k): encode(v) for k, v in obj.items()}}
        if type(obj).__module__ == "fiberdesign.surrogate.classifier" and type(obj).__name__ in MEMBER_CLASSES:
            return {"estimator": type(obj).__name__, "state": {k: encode(v) for k, v in vars(obj).items()}}
        raise TypeError(type(obj).__name__)

    try:
        return json.dumps([encode(m) for m in members])
    except TypeError:
        return None


def decode_members(text: str) -> list:
    """Inverse of :func:`encode_members`; builds no class outside :data:`MEMBER_CLASSES`."""
    from . import classifier

    def decode(obj):
        if isinstance(obj, list):
            raise ValueError("a bare list")
        if not isinstance(obj, dict):
            return obj
        if "array" in obj:
            return np.asarray(obj["array"], dtype=obj["dtype"])
        if "list" in obj:
            items = [decode(v) for v in obj["list"]]
            return tuple(items) if obj.get("tuple") else items
        if "dict" in obj:
            return {k: decode(v) for k, v in obj["dict"].items()}
        if obj.get("estimator") in MEMBER_CLASSES:
            cls = getattr(classifier, obj["estimator"])
            estimator = cls.__new__(cls)
            estimator.__dict__.update({k: decode(v) for k, v in obj["state"].items()})
            return estimator
        raise ValueError(f"unknown entry {sorted(obj)[:3]}")

    return [decode(m) for m in json.loads(text)]


@dataclass
class Surrogate:
    classifier: object  # a fitted BridgingClassifier
    feature_set: str  # key of features.MODEL_FEATURES
    base: object  # fiberdesign.Scene: constants of every prediction
    card: dict = field(default_factory=dict)
    runs: list = field(default_factory=list)  # the training runs: name, outcome, design values (SI)
    members: list = field(default_factory=list)  # bootstrap refits of the classifier: the model's uncertainty

    @property
    def runs_table(self):
        """The training runs as a DataFrame (run, outcome, bridged, one SI column per variable)."""
        import pandas as pd

        return pd.DataFrame(self.runs)

    @property
    def run_columns(self) -> dict:
        """The training runs as columns of numpy arrays (run, outcome, bridged, SI per variable)."""
        keys = self.runs[0].keys() if self.runs else ()
        return {k: np.asarray([r[k] for r in self.runs]) for k in keys}

    @property
    def defaults(self) -> dict[str, float]:
        """SI value of every design variable in the base scene (what a missing value takes)."""
        from .variables import VARIABLES

        return {name: var.of(self.base) for name, var in VARIABLES.items()}

    @property
    def features(self) -> list[str]:
        return list(MODEL_FEATURES[self.feature_set])

    @property
    def exposure(self) -> bool:
        """True for the exposure form (a catch hazard per fiber pumped): it answers for any pumped volume."""
        return self.feature_set in EXPOSURE_SETS

    @property
    def pumped_volume(self) -> float:
        """m³ of fluid every training run pumped (the base scene's; the answer's default)."""
        return pumped_volume(self.base)

    def feature_table(self, values, volume: float | None = None):
        return physics_features(values, self.base, volume)[self.features]

    def probability(self, values, volume: float | None = None) -> np.ndarray:
        """P(bridge) at each design point (``values``: mapping or DataFrame of SI arrays by variable name)
        for ``volume`` m³ pumped (default :attr:`pumped_volume`; another volume needs the exposure form)."""
        return self.classifier.predict_proba(self.feature_table(values, self.checked_volume(volume)))[:, 1]

    @property
    def gated(self) -> bool:
        """True for a gated hazard (classifier.GatedPairwiseHazard): P = G (1 - exp(-n lambda))."""
        return getattr(self.classifier, "family", "") == "hazard-gated"

    def gate_parts(self, values, volume: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(ln(n lambda), the gate's logit) at each point of a gated model: P = G (1 - exp(-exp(eta)))."""
        return self.classifier.gate_parts(self.feature_table(values, self.checked_volume(volume)))

    def member_gate_parts(self, values) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`gate_parts` of every bootstrap refit (each refits x points)."""
        return self.member_gate_parts_of(self.feature_table(values))

    def member_gate_parts_of(self, features) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`member_gate_parts` at rows of model inputs (the fast table's nodes give them directly)."""
        parts = [m.gate_parts(features) for m in self.members]
        return np.stack([p[0] for p in parts]), np.stack([p[1] for p in parts])

    def log_expected_plugs(self, values, volume: float | None = None) -> np.ndarray:
        """ln of the expected plugs at each point (the exposure form): P = 1 - exp(-exp(this))."""
        return self.classifier.log_expected_plugs(self.feature_table(values, self.checked_volume(volume)))

    def band(self, values, level: float = 0.95, volume: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The central ``level`` interval of P over the bootstrap refits (:attr:`members`), per point."""
        if not self.members:
            raise InputError("model", "a model trained with bootstrap refits (its uncertainty)", "none",
                             hint="train it again: fiberdesign train")
        return self.band_of_inputs(self.feature_table(values, self.checked_volume(volume)), level)

    def band_of_inputs(self, X, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`band` at rows of model inputs ``X`` (the fast table's nodes give them directly)."""
        tail = (1 - level) / 2 * 100
        low, high = np.empty(len(X)), np.empty(len(X))
        for start in range(0, len(X), 20_000):  # members x chunk at a time: a grid's draws would fill GBs
            chunk = X.iloc[start:start + 20_000]
            low[start:start + len(chunk)], high[start:start + len(chunk)] = np.percentile(
                self._member_draws(chunk), [tail, 100 - tail], axis=0)
        return low, high

    def member_probabilities(self, values, volume: float | None = None) -> np.ndarray:
        """P at each point from every bootstrap refit (members x points)."""
        return self._member_draws(self.feature_table(values, self.checked_volume(volume)))

    def _member_draws(self, features) -> np.ndarray:
        """P of every bootstrap refit (members x rows) at rows of model inputs."""
        return np.stack([m.predict_proba(features)[:, 1] for m in self.members])

    def checked_volume(self, volume: float | None) -> float | None:
        """``volume`` (m³), refused unless the model can answer for it (:func:`fiberdesign.surrogate.features.checked_volume`)."""
        return checked_volume(volume, self.pumped_volume, self.exposure)

    @property
    def ranges(self) -> dict[str, tuple[float, float]]:
        """Training range of each design variable, SI (from the card)."""
        return {k: tuple(v) for k, v in self.card.get("variable_ranges", {}).items()}

    def save(self, path: str | Path) -> Path:
        import skops.io as sio

        path = Path(path)
        if path.suffix != ".skops":
            path = path.with_suffix(".skops")
        path.parent.mkdir(parents=True, exist_ok=True)
        payload = {"format": "fiberdesign-surrogate", "format_version": FORMAT_VERSION,
                   "classifier": self.classifier, "feature_set": self.feature_set,
                   "base_scene": json.dumps(self.base.to_dict()), "card": json.dumps(self.card),
                   "runs": json.dumps(self.runs)}
        packed = encode_members(self.members)
        if packed is not None:
            payload["members_json"] = packed
        else:
            payload["members"] = list(self.members)
        tmp = path.with_name(path.name + ".tmp")
        sio.dump(payload, tmp)
        tmp.replace(path)
        card_path(path).write_text(json.dumps(self.card, indent=2))
        return path


def load_model(path: str | Path) -> Surrogate:
    """Read a model file written by :meth:`Surrogate.save`; refuse anything else clearly."""
    import sklearn
    import skops.io as sio

    from fiberdesign.scene import Scene

    path = Path(path)
    where = f"model file {path}"
    if not path.is_file():
        raise InputError("--model", "an existing .skops model file", str(path))
    try:
        untrusted = set(sio.get_untrusted_types(file=path))
    except Exception as err:  # a zip that is not one, truncated, not skops
        raise InputError(where, "a fiberdesign model (.skops)", "unreadable", hint=f"{type(err).__name__}: {err}") from None
    foreign = sorted(untrusted - ALLOWED_TYPES)
    if foreign and {f"fiberdesign.{name}" for name in foreign} <= ALLOWED_TYPES:
        raise InputError(where, "a model written since the surrogate became fiberdesign.surrogate",
                         "a model of the top-level package 'surrogate' (fiberdesign 0.1)",
                         hint="retrain it: its card's made_by names the command (for the shipped model: make model)")
    if foreign:
        raise InputError(where, "only the types a fiberdesign model holds", ", ".join(foreign),
                         hint="the file was not written by fiberdesign train; it is not loaded")
    try:
        payload = sio.load(path, trusted=sorted(untrusted))
    except Exception as err:
        raise InputError(where, "a fiberdesign model (.skops)", "corrupt", hint=f"{type(err).__name__}: {err}") from None
    if not isinstance(payload, dict) or payload.get("format") != "fiberdesign-surrogate":
        raise InputError(where, "a fiberdesign model (.skops)", "another kind of file")
    if payload.get("format_version") != FORMAT_VERSION:
        raise InputError(where, f"model format version {FORMAT_VERSION}", payload.get("format_version"),
                         hint="retrain it with `fiberdesign train`")
    card = json.loads(payload["card"])
    trained_with = card.get("versions", {}).get("scikit-learn", "")
    if trained_with.split(".")[:2] != sklearn.__version__.split(".")[:2]:
        raise InputError(where, f"a model trained with scikit-learn {'.'.join(sklearn.__version__.split('.')[:2])}",
                         trained_with or "unknown", hint="retrain it with `fiberdesign train`")
    if payload.get("feature_set") not in MODEL_FEATURES:
        raise InputError(where, f"feature set among {', '.join(MODEL_FEATURES)}", payload.get("feature_set"))
    check_card_copy(path, card)
    return Surrogate(classifier=payload["classifier"], feature_set=payload["feature_set"],
                     base=Scene.from_dict(json.loads(payload["base_scene"])), card=card,
                     runs=json.loads(payload.get("runs", "[]")), members=_members(payload, where))


def _members(payload: dict, where: str) -> list:
    """The bootstrap refits of a model file's payload (JSON, or skops objects)."""
    if "members_json" in payload:
        try:
            return decode_members(payload["members_json"])
        except (ValueError, TypeError, KeyError, AttributeError) as err:
            raise InputError(where, "a fiberdesign model (.skops)", "corrupt bootstrap refits",
                             hint=f"{type(err).__name__}: {str(err)[:100]}") from None
    return list(payload.get("members", []))


def label_rule(card: dict):
    """The outcome rule a model's labels follow (``card["label_rule"]``, :class:`fiberdesign.outcome.OutcomeCriteria`).
    A card without one predates the record, when training took only the first rule's labels
    (:data:`fiberdesign.outcome.FIRST_RULE`)."""
    from fiberdesign.outcome import FIRST_RULE, OutcomeCriteria

    recorded = card.get("label_rule")
    return OutcomeCriteria.from_record(recorded) if recorded is not None else FIRST_RULE


def card_path(model_path) -> Path:
    """``<name>.card.json`` beside model file ``<name>.skops``."""
    path = Path(model_path)
    return path.with_name(path.stem + ".card.json")


def check_card_copy(model_path, card: dict) -> None:
    """Refuse a ``.card.json`` beside the model that is not a copy of ``card``, the card inside the model
    (the record). No copy at all is fine."""
    copy_path = card_path(model_path)
    if not copy_path.exists():
        return
    where = f"model card {copy_path}"
    remedy = f"the record is the card inside {Path(model_path).name}; delete this copy or let fiberdesign train " \
             "write it"
    try:
        copy = json.loads(copy_path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError) as err:
        raise InputError(where, "the JSON copy of the card inside the model", "unreadable",
                         hint=f"{type(err).__name__}; {remedy}") from None
    record = json.loads(json.dumps(card))
    if copy != record:
        keys = ["(not a table)"]
        if isinstance(copy, dict):
            keys = sorted(k for k in set(copy) | set(record) if copy.get(k) != record.get(k))
        raise InputError(where, "a copy of the card inside the model", f"a card that differs in {', '.join(keys)}",
                         hint=remedy)


SHIPPED = "bridging_model.skops"


def default_model_path() -> Path:
    """The model shipped in data/ (installed as fiberdesign.data)."""
    from importlib.resources import files

    return Path(str(files("fiberdesign.data") / SHIPPED))


def _model_path(path) -> Path:
    if path is None:
        shipped = default_model_path()
        if not shipped.is_file():
            raise InputError("--model", "a trained model; none is shipped in data/ yet", str(shipped),
                             hint="train one: fiberdesign train RUNS... --out data/bridging_model")
        return shipped
    return Path(path)


def base_density(path: str | Path | None) -> float:
    """The fluid density (kg/m³) of the model's base scene, which a volume rate given to ``check`` or
    ``envelope`` is converted with (ṁ = ρ Q): read from the fast table beside the model when there is one
    (milliseconds), else from the model."""
    from .table import file_sha256, load_table, table_path

    path = _model_path(path)
    if table_path(path).is_file():
        return load_table(table_path(path), file_sha256(path)).base.fluid.density
    return resolve_model(path).base.fluid.density


def resolve_model(path: str | Path | None) -> Surrogate:
    """``path``, or the shipped model; a clear error when neither exists."""
    return load_model(_model_path(path))


def resolve_fast(path: str | Path | None, values: dict | None = None, exact: bool = False,
                 labels: dict | None = None, written: dict | None = None):
    """The model's fast table (:mod:`fiberdesign.surrogate.table`) when it exists and can answer for ``values``, else
    the exact model (with a note on stderr saying why). A table or card copy beside the model that does not
    belong to it is refused (module docstring), whichever answers; ``exact`` skips the table. ``values``
    (SI by variable name) are validated against the base scene first, and ``written`` (the same values as
    the user wrote them) against the bare-number rule (:func:`~fiberdesign.surrogate.variables.refuse_unit_slips`),
    before the slower model loads; ``labels`` names them in the error."""

    from .table import file_sha256, load_table, table_path
    from .variables import checked_point, refuse_unit_slips

    path = _model_path(path)
    if not exact:
        if not path.is_file():
            raise InputError("--model", "an existing .skops model file", str(path))
        tpath = table_path(path)
        if not tpath.is_file():
            log.info("no fast table %s beside the model; using the exact model", tpath.name)
        else:
            table = load_table(tpath, file_sha256(path))
            check_card_copy(path, table.card)
            checked_point(table.base, values or {}, labels)
            refuse_unit_slips(written or {}, table.ranges, labels)
            if not table.error.get("within_tolerance", False):
                error = table.error
                if error["max_abs"] > error["tolerance"]:
                    log.info("the fast table differs from the model by up to %.3g (> %s); using the exact model",
                             error["max_abs"], error["tolerance"])
                else:
                    log.info("the fast table's 95 %% band differs from the model's by up to %.3g (> %s); using the "
                             "exact model", error.get("band_max_abs", float("nan")), error.get("band_tolerance"))
            elif not table.covers(values or {}):
                log.info("a variable the runs did not vary is set; using the exact model")
            elif table.outside(values or {}):
                log.info("%s outside the training range: the table holds no nodes there; using the exact model "
                         "(it extrapolates, with a warning)", ", ".join(table.outside(values or {})))
            else:
                return table
    model = load_model(path)
    checked_point(model.base, values or {}, labels)
    refuse_unit_slips(written or {}, model.ranges, labels)
    return model


def write_table(model_path, *, made_by: dict | None = None):
    """Build the fast table of the model file ``model_path`` from the model and write it beside it;
    returns the table."""
    from .table import build_table, file_sha256, table_path

    model = load_model(model_path)
    table = build_table(model, model_sha256=file_sha256(model_path), made_by=made_by)
    table.save(table_path(model_path))
    return table

