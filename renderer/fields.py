"""Field specs: how one request field is typed, bounded, documented and shown, stated once.

The request's table (renderer/request.py), the camera's (renderer/camera.py), each light type's
(renderer/lights/) and the objects' are built from :class:`Spec`. The server's pydantic models, the
README table, the CLI help and the page's sliders (through the stream's hello) are generated from
them, and :func:`check_value` is the one place a value is checked against its spec.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

from renderer.errors import RequestError, quote


@dataclass(frozen=True)
class Slider:
    """How the page shows a field: a linear or logarithmic slider over [min, max]."""

    scale: str  # "linear" or "log"
    min: float
    max: float
    step: float = 0.0  # 0: any value (a log slider's steps are in the exponent)
    at_most: str = ""  # another field of the same object this one may not exceed (the page keeps it so)


@dataclass(frozen=True)
class Spec:
    """How one scalar or vector field is checked: its kind, bounds, choices and documentation."""

    kind: str  # "int", "float", "str", "vec3", "bool"
    default: Any
    doc: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] | None = None
    nullable: bool = False
    power_of_two: bool = False
    unit: str = ""
    slider: Slider | None = None
    # How a frame is shown, not what is rendered: the linear image, a stream's accumulated mean and the
    # reference do not depend on it, so changing it shows the kept mean again instead of restarting it.
    display: bool = False

    def schema(self) -> dict[str, Any]:
        """The spec as JSON for clients (the stream's hello): kind, doc, unit, bounds, slider."""
        out: dict[str, Any] = {"kind": self.kind, "doc": self.doc}
        for key in ("unit", "lo", "hi", "choices"):
            value = getattr(self, key)
            if value not in (None, ""):
                out[key] = list(value) if key == "choices" else value
        if self.slider is not None:
            out["slider"] = asdict(self.slider)
        if self.display:
            out["display"] = True
        return out


def check_value(name: str, value: Any, spec: Spec) -> Any:
    """Type- and range-check one value against its spec; raise :class:`RequestError` naming it."""
    if value is None:
        if spec.nullable or spec.default is None:
            return None
        raise RequestError(name, "must not be null")
    if spec.kind == "vec3":
        if not isinstance(value, list | tuple) or len(value) != 3:
            raise RequestError(name, "must be a list of 3 numbers")
        return tuple(_number(f"{name}[{i}]", v, spec) for i, v in enumerate(value))
    if spec.kind == "str":
        if not isinstance(value, str):
            raise RequestError(name, "must be a string")
        if spec.choices is not None and value not in spec.choices:
            raise RequestError(name, f"must be one of {', '.join(spec.choices)}, not {quote(value)}")
        return value
    if spec.kind == "int":
        # A float is whole or not only when finite: int(NaN) and int(inf) raise, not refuse.
        if (isinstance(value, bool) or not isinstance(value, int | float)
                or (isinstance(value, float) and not (math.isfinite(value) and value.is_integer()))):
            raise RequestError(name, "must be an integer")
        value = int(value)
        _range(name, value, spec)
        if spec.power_of_two and value & (value - 1):
            raise RequestError(name, f"must be a power of two, not {value}")
        return value
    return _number(name, value, spec)


def _number(name: str, value: Any, spec: Spec) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise RequestError(name, "must be a finite number")
    value = float(value)
    _range(name, value, spec)
    return value


def _shown(value: float) -> str:
    """A bound or a value as the user wrote it: 100000000, not 1e+08, and 20.0000001, not 20 (%g keeps
    six digits): a whole number as one, anything else as the shortest text that reads back the same."""
    return str(int(value)) if float(value).is_integer() and abs(value) < 1e16 else repr(float(value))


def _range(name: str, value: float, spec: Spec) -> None:
    if spec.lo is not None and value < spec.lo:
        raise RequestError(name, f"must be >= {_shown(spec.lo)}, not {_shown(value)}")
    if spec.hi is not None and value > spec.hi:
        raise RequestError(name, f"must be <= {_shown(spec.hi)}, not {_shown(value)}")


def parse_fields(name: str, value: Any, specs: dict[str, Spec]) -> tuple[tuple[str, Any], ...]:
    """An object of fields checked against `specs`, as sorted (key, value) pairs without nulls."""
    if value is None:
        return ()
    if not isinstance(value, Mapping):
        raise RequestError(name, "must be an object")
    parsed = []
    for key, item in value.items():
        if key not in specs:
            raise RequestError(f"{name}.{key}", f"unknown field (known: {', '.join(specs)})")
        checked = check_value(f"{name}.{key}", item, specs[key])
        if checked is not None:
            parsed.append((key, checked))
    return tuple(sorted(parsed))
