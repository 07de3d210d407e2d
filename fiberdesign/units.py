"""Field units at the edges, SI inside: the one place where pint converts.

Accepted forms of a quantity: a float or int (already SI), a string with a
unit (``"60 cP"``, ``"15 g/L"``, ``"1 kg/s"``, ``"0.25 in"``, ``"3.7 MPa"``),
or a :class:`pint.Quantity`. Every value that reaches a formula comes through
:func:`to_si`: it refuses anything but these forms, values that are not finite,
and text that pint would have to evaluate at length (see :func:`check_quantity_text`).
"""

from __future__ import annotations

import functools
import math
import re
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
    "dimensionless": "",
}


@functools.lru_cache(maxsize=1)
def registry():
    """The shared pint registry (created on first use: pint import is slow).

    Its parsed unit definitions are cached in the user's cache folder (pint's ``cache_folder``), which
    takes 0.1 s off every start (``fiberdesign check``); without a writable cache folder it parses them.
    """
    import pint

    try:
        ureg = pint.UnitRegistry(cache_folder=":auto:")
    except Exception:  # no writable cache folder
        ureg = pint.UnitRegistry()
    ureg.define("cP = centipoise")
    return ureg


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
        A bare number is taken as SI already.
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
    if isinstance(value, Real):
        try:
            si = float(value)
        except OverflowError:  # an integer of hundreds of digits
            raise InputError(where, "a finite number", value) from None
    else:
        if isinstance(value, str):
            check_quantity_text(value, where, expected)
        ureg = registry()
        try:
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
    if not math.isfinite(si):
        raise InputError(where, "a finite number", value)
    return si


def format_si(value: float, unit: str, field_unit: str) -> str:
    """Format an SI value in a field unit, e.g. ``format_si(0.06, 'Pa*s', 'cP') -> '60 cP'``."""
    if not math.isfinite(value):
        return f"{value} {field_unit}"
    magnitude = registry().Quantity(value, unit).to(field_unit).magnitude
    return f"{magnitude:.6g} {field_unit}"
