"""The one error type of bad input, shared by every layer that validates (request, lights, scenes)."""

from __future__ import annotations


class RequestError(ValueError):
    """A request field is missing its type, out of range or unknown. The message names the field."""

    def __init__(self, field_name: str, message: str) -> None:
        super().__init__(f"{field_name}: {message}")
        self.field = field_name
        self.reason = message
