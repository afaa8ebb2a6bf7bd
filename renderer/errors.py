"""The one error type of bad input, shared by every layer that validates (request, lights, scenes)."""

from __future__ import annotations

import re

MAX_QUOTED = 60  # characters of a bad value or name that an error message repeats


def quote(value: object, limit: int = MAX_QUOTED) -> str:
    """A value's repr for an error message, cut to `limit` characters (a 10 MB name stays short)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


class RequestError(ValueError):
    """A request field is missing its type, out of range or unknown. The message names the field."""

    def __init__(self, field_name: str, message: str) -> None:
        field_name = field_name if len(field_name) <= MAX_QUOTED else field_name[: MAX_QUOTED - 3] + "..."
        super().__init__(f"{field_name}: {message}")
        self.field = field_name
        self.reason = message

    @property
    def location(self) -> list[str]:
        """The field as a path of names and list indices, as pydantic's ``loc`` has it (the REST replies'
        ``detail[].loc``): ``lights[0].cutoff_deg`` -> ``["lights", "0", "cutoff_deg"]``."""
        return [part for part in re.split(r"[.\[\]]+", self.field) if part]


class NonFiniteImage(RuntimeError):
    """A frame came out with NaN or infinite values: refused, never shown (a renderer fault, not bad input)."""

    def __init__(self, view: str, fraction: float) -> None:
        super().__init__(f"the {view} view had non-finite values in {fraction:.1%} of its pixels; the frame was "
                         "refused (a renderer fault: please report the request)")
        self.fraction = fraction


class RenderCancelled(RuntimeError):
    """A render was stopped between passes because its result is no longer wanted."""
