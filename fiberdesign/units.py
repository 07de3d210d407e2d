"""Field units at the edges, SI inside: the one place where pint converts.

Accepted forms of a quantity: a float or int (already SI), a string with a
unit (``"60 cP"``, ``"15 g/L"``, ``"1 kg/s"``, ``"0.25 in"``, ``"3.7 MPa"``),
or a :class:`pint.Quantity`.
"""

from __future__ import annotations

import functools
import math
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
        When the text does not parse or the unit has the wrong dimension.
    """
    if isinstance(value, bool):
        raise InputError(where, f"a number or a quantity in {SI_UNITS[kind] or 'no unit'}", value)
    if isinstance(value, Real):
        return float(value)
    ureg = registry()
    try:
        quantity = ureg.Quantity(value) if isinstance(value, str) else value
        if not hasattr(quantity, "to"):
            raise TypeError(type(value).__name__)
        if kind == "dimensionless" and isinstance(quantity, ureg.Quantity) and quantity.dimensionless:
            return float(quantity.to("").magnitude)
        return float(quantity.to(SI_UNITS[kind]).magnitude)
    except Exception as err:  # pint raises several types; all mean "bad input"
        expected = SI_UNITS[kind] or "a dimensionless number"
        raise InputError(where, f"a quantity convertible to {expected}", value,
                         hint=str(err).splitlines()[0] if str(err) else "") from None


def format_si(value: float, unit: str, field_unit: str) -> str:
    """Format an SI value in a field unit, e.g. ``format_si(0.06, 'Pa*s', 'cP') -> '60 cP'``."""
    if not math.isfinite(value):
        return f"{value} {field_unit}"
    magnitude = registry().Quantity(value, unit).to(field_unit).magnitude
    return f"{magnitude:.6g} {field_unit}"
