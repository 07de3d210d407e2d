"""Field units at the edges, SI inside: the one place where pint converts.

Accepted forms of a quantity: a string with a unit (``"60 cP"``, ``"15 g/L"``,
``"1 kg/s"``, ``"0.25 in"``, ``"3.7 MPa"``), a :class:`pint.Quantity`, or a bare
number.

**The bare-number rule, the same in the CLI, the API and TOML:** a bare number
(a float, an int, or text that is a number alone, ``"0.06"``) is in SI units.
Where the program knows the range a value should lie in (a model's training
range; the paper's fiber moduli for a calibration), a bare number more than
:data:`UNIT_SLIP_FACTOR` times outside it is refused as a likely unit slip
(``viscosity=60`` meant as cP is 60 Pa·s, 200 times the training range's top):
:func:`refuse_unit_slip`. Written with its unit, the same value is answered
(with an extrapolation warning). Every value that reaches a formula comes through
:func:`to_si`: it refuses anything but these forms, values that are not finite,
and text that pint would have to evaluate at length (see :func:`check_quantity_text`).
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import re
import tempfile
from numbers import Real

from .errors import InputError

# The SI unit of each physical dimension a scene uses.
SI_UNITS = {
    "length": "m",
    "density": "kg/m**3",
    "viscosity": "Pa*s",
    "pressure": "Pa",
    "mass_flow_rate": "kg/s",
    "loading": "kg/m**3",
    "time": "s",
    "surface_energy": "J/m**2",
    "volume": "m**3",
    "volume_flow_rate": "m**3/s",
    "dimensionless": "",
}


@functools.lru_cache(maxsize=1)
def registry():
    """The shared pint registry (created on first use: pint import is slow).

    Its parsed unit definitions are cached in the user's cache folder (pint's ``cache_folder``), which
    takes 0.1 s off every start (``fiberdesign check``); without a writable cache folder it parses them.
    """
    import pint

    # the redefinitions of DEFINITIONS are deliberate (pint would log a warning for each)
    try:
        ureg = pint.UnitRegistry(cache_folder=":auto:", on_redefinition="ignore")
    except Exception:  # no writable cache folder
        ureg = pint.UnitRegistry(on_redefinition="ignore")
    for definition in DEFINITIONS:
        ureg.define(definition)
    return ureg


# Added to pint's defaults. The oilfield units take their conventional meanings, which pint's own names do
# not: pint's "bbl" is a 31.5-gallon barrel (the oil barrel is 42), its "Mgal" a megagallon (the oilfield's M
# is a thousand: Mgal = 1 000 gal) and its "ppt" a picopint (the oilfield's is lb per 1 000 gal).
DEFINITIONS = (
    "cP = centipoise",
    "bbl = oil_barrel",  # the oil barrel (42 gal), 0.158987 m³
    "Mgal = 1000 * gallon",  # a thousand US gallons
    "ppt = pound / Mgal",  # lb per 1 000 gal, a fiber or gel loading: 0.1198 kg/m³
    "ppg = pound / gallon",  # lb per gallon, a fluid density or a proppant concentration
    "bpm = bbl / minute",  # barrels per minute, a pump rate
    "gpm = gallon / minute",
)


# A quantity text that is a plain number times a product or quotient of unit names ("12 g/L", "1e-3 Pa*s",
# "15kg/m**3", "2 m**-1"): its value is linear in the number, so pint's factor for the unit text serves any
# number. No "+", parentheses or bare "-" (which would make it an expression that is not linear).
_PLAIN_QUANTITY = re.compile(r"\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*\*?\s*"
                             r"([A-Za-z_][A-Za-z0-9_/* ]*(?:(?:\*\*|\^)-?\d+[A-Za-z0-9_/* ]*)*)\s*")


class UnitFactors:
    """pint's conversion factor from one unit text to another, kept on disk between runs.

    ``import pint`` and its registry take 0.5-1 s on a small machine, more than the whole budget of a
    design check (0.5 s). pint stays the only converter: the first time a pair of units is met, pint
    computes its factor (``Quantity(1, unit).to(target)``, the factor pint multiplies any value by), and
    later processes reuse it from a JSON file in fiberdesign's cache folder
    (:func:`fiberdesign.outputs.cache_root`). The file is keyed by pint's installation and :data:`DEFINITIONS`, so an upgrade or a new
    definition starts a new one; without a writable cache folder every process asks pint.
    """

    def __init__(self):
        self._factors: dict[str, float] | None = None
        self._path: str | None = None

    def _file(self) -> str | None:
        import importlib.util

        spec = importlib.util.find_spec("pint")
        origin = spec.origin if spec else None
        if origin is None:
            return None
        stamp = f"{origin}:{os.stat(origin).st_mtime_ns}:{DEFINITIONS}"
        from .outputs import cache_root

        return os.path.join(cache_root(), f"unit-factors-{hashlib.sha256(stamp.encode()).hexdigest()[:16]}.json")

    def _load(self) -> dict[str, float]:
        if self._factors is None:
            self._factors = {}
            try:
                self._path = self._file()
                with open(self._path, encoding="utf-8") as handle:
                    self._factors = {pair: float(factor) for pair, factor in json.load(handle).items()}
            except (OSError, ValueError, TypeError, AttributeError):
                pass  # no file yet, or not readable: pint answers, and the file is written afresh
        return self._factors

    def factor(self, unit: str, target: str) -> float:
        """The number pint multiplies a value in ``unit`` by to express it in ``target``; pint's errors
        (unknown unit, other dimension) pass through."""
        factors = self._load()
        pair = f"{unit} -> {target}"
        if pair not in factors:
            factors[pair] = float(registry().Quantity(1.0, unit).to(target).magnitude)
            self._save()
        return factors[pair]

    def _save(self) -> None:
        if not self._path:
            return
        try:
            os.makedirs(os.path.dirname(self._path), exist_ok=True)
            handle, temporary = tempfile.mkstemp(dir=os.path.dirname(self._path), suffix=".tmp")
            with os.fdopen(handle, "w", encoding="utf-8") as out:
                json.dump(self._factors, out)
            os.replace(temporary, self._path)
        except OSError:
            pass  # a read-only cache folder: the next process asks pint again


UNIT_FACTORS = UnitFactors()


def convert(value: float, unit: str, target: str) -> float:
    """``value`` in ``unit`` expressed in ``target`` (multiplicative units of one dimension)."""
    return value * UNIT_FACTORS.factor(unit, target)


def _plain_quantity_to(text: str, target: str) -> float | None:
    """The value of plain quantity text in ``target`` through :class:`UnitFactors`; None for other text
    and for any text pint refuses (the full parse then names the error)."""
    match = _PLAIN_QUANTITY.fullmatch(text)
    if match is None or "-" in re.sub(r"(\*\*|\^)-", "", match.group(2)):
        return None
    try:
        return convert(float(match.group(1)), match.group(2).strip(), target)
    except Exception:  # pint raises several types; the full parse below reports them
        return None


MAX_QUANTITY_TEXT = 100  # characters of a quantity written as text
MAX_UNIT_POWER = 12  # largest |exponent| of a unit ("m**3", "s^-2")
_POWER = re.compile(r"(\*\*|\^)")
_EXPONENT = re.compile(r"\s*([+-]?\s*\d{1,2}(?:\.\d+)?)(?![\d.])")


def check_quantity_text(text: str, where: str, expected: str) -> None:
    """Refuse quantity text whose evaluation could explode, before pint sees it.

    pint evaluates its input as arithmetic: ``"9**9**9 m"`` is a power tower of
    369 million digits that never finishes. Powers are allowed only of a unit
    name (``m**3``, ``s^-2``, ``kg*m**-3``) with an exponent of at most two digits,
    never chained, and the text is at most :data:`MAX_QUANTITY_TEXT` characters.
    Written here because pint has no bounded-evaluation mode.
    """
    if len(text) > MAX_QUANTITY_TEXT:
        raise InputError(where, f"a quantity of at most {MAX_QUANTITY_TEXT} characters, such as "
                         f"'1.5 {expected}'", text)
    for match in _POWER.finditer(text):
        before = text[:match.start()].rstrip()
        exponent = _EXPONENT.match(text, match.end())
        after = text[exponent.end():].lstrip() if exponent else ""
        if not (before and (before[-1].isalpha() or before[-1] == "_") and exponent
                and abs(float(exponent.group(1).replace(" ", ""))) <= MAX_UNIT_POWER
                and not after.startswith(("**", "^"))):
            raise InputError(where, f"a number and a unit, with powers only of unit names (such as "
                             f"'kg/m**3', exponents up to {MAX_UNIT_POWER})", text)


def to_si(value, kind: str, where: str) -> float:
    """Convert ``value`` to a float in the SI unit of ``kind``.

    Parameters
    ----------
    value : float, str or pint.Quantity
        A bare number (also as text, ``"0.06"``) is taken as SI already.
    kind : str
        A key of :data:`SI_UNITS` (``"viscosity"``, ``"length"``...).
    where : str
        ``"Class.field"``, named in the error on a bad value.

    Raises
    ------
    InputError
        When the value is not a number, a quantity or quantity text, when the
        text does not parse or the unit has the wrong dimension, and when the
        value is not finite (nan, inf, or beyond the range of a float).
    """
    expected = SI_UNITS[kind] or "a dimensionless number"
    if isinstance(value, bool) or not isinstance(value, (Real, str)) and not hasattr(value, "to"):
        raise InputError(where, f"a number or a quantity in {SI_UNITS[kind] or 'no unit'}", value)
    if is_bare_number(value):
        try:
            si = float(value)
        except OverflowError:  # an integer of hundreds of digits
            raise InputError(where, "a finite number", value) from None
    else:
        if isinstance(value, str):
            check_quantity_text(value, where, expected)
        try:
            si = _plain_quantity_to(value, SI_UNITS[kind]) if isinstance(value, str) else None
            if si is not None:
                return _finite(si, value, where)
            ureg = registry()
            quantity = ureg.Quantity(value) if isinstance(value, str) else value
            if not hasattr(quantity, "to"):
                raise TypeError(type(value).__name__)
            if kind == "dimensionless" and isinstance(quantity, ureg.Quantity) and quantity.dimensionless:
                si = float(quantity.to("").magnitude)
            else:
                si = float(quantity.to(SI_UNITS[kind]).magnitude)
        except Exception as err:  # pint raises several types; all mean "bad input"
            message = str(err).splitlines()[0] if str(err) else type(err).__name__
            raise InputError(where, f"a quantity convertible to {expected}", value, hint=message[:120]) from None
    return _finite(si, value, where)


def is_bare_number(value) -> bool:
    """True for a number without a unit: a float or an int (not a bool), or text that is a number alone
    (``"0.06"``, ``" 12 "``, ``"1e-3"``)."""
    if isinstance(value, bool):
        return False
    if isinstance(value, Real):
        return True
    if isinstance(value, str) and len(value) <= MAX_QUANTITY_TEXT:
        try:
            float(value)
        except ValueError:
            return False
        return True
    return False


UNIT_SLIP_FACTOR = 10.0  # a bare number this many times outside the known range is taken for a unit slip


def refuse_unit_slip(value, si: float, known: tuple[float, float], where: str, si_unit: str, unit: str,
                     range_name: str) -> None:
    """An InputError when ``value`` is a bare number whose SI reading ``si`` lies more than
    :data:`UNIT_SLIP_FACTOR` times outside ``known`` (low, high; SI), named ``range_name``. The message gives
    the SI reading in the field ``unit`` and asks for the unit; a value given with its unit is never
    refused here."""
    low, high = known
    if not is_bare_number(value) or not math.isfinite(si) or low / UNIT_SLIP_FACTOR <= si <= high * UNIT_SLIP_FACTOR:
        return
    factor, side = (si / high, "above") if si > high else ((low / si, "below") if si > 0 else (math.inf, "below"))
    reading = f"{si:g} {si_unit}" + (f" = {format_si(si, si_unit, unit)}" if unit != si_unit else "")
    raise InputError(where, f"written with its unit (a bare number is SI: {reading}, {factor:.3g} x {side} "
                     f"{range_name} {format_si(low, si_unit, unit)} - {format_si(high, si_unit, unit)})", value,
                     hint=f"e.g. '{value} {unit}' if {unit} was meant")


def _volume_rate(value, where: str) -> float | None:
    """``value`` in m³/s when it is a volume rate given with its unit, else None (a bare number never is)."""
    if is_bare_number(value):
        return None
    try:
        return to_si(value, "volume_flow_rate", where)
    except InputError:
        return None


def is_volume_rate(value) -> bool:
    """True for a volume rate given with its unit (``"10 bpm"``, a pint Quantity in m³/s); a bare number is
    never one (it is a mass rate in kg/s)."""
    return _volume_rate(value, "rate") is not None


def mass_rate_to_si(value, density, where: str) -> float:
    """kg/s from a mass rate (``"0.8 kg/s"``, ``"100 lb/min"``, a bare number: kg/s), or from a volume rate
    (``"10 bbl/min"``, ``"10 bpm"``, ``"300 gpm"``, ``"0.01 m**3/s"``) times the fluid's ``density`` (kg/m³):
    ṁ = ρ Q. ``density`` may be a function returning it, called only for a volume rate (looking it up can
    cost a file read); None refuses a volume rate (nothing to convert it with)."""
    volume_rate = _volume_rate(value, where)
    if volume_rate is None:
        try:
            return to_si(value, "mass_flow_rate", where)
        except InputError as error:
            if is_bare_number(value):
                raise
            raise InputError(where, "a mass rate (kg/s, lb/min) or a volume rate (m**3/s, bbl/min, bpm, gpm)",
                             value, hint=error.hint) from None
    density = density() if callable(density) else density
    if density is None:
        raise InputError(where, "a mass rate here (a volume rate needs the fluid's density: give it in a "
                         "scene, or as kg/s)", value)
    return volume_rate * density


def _finite(si: float, value, where: str) -> float:
    if not math.isfinite(si):
        raise InputError(where, "a finite number", value)
    return si


def format_si(value: float, unit: str, field_unit: str) -> str:
    """Format an SI value in a field unit, e.g. ``format_si(0.06, 'Pa*s', 'cP') -> '60 cP'``."""
    if not math.isfinite(value):
        return f"{value} {field_unit}"
    magnitude = convert(value, unit, field_unit)
    return f"{magnitude:.6g} {field_unit}"
