"""Errors the planner raises on purpose; each says what is wrong and where."""

from __future__ import annotations

from runtime import BrickworkError


class BlueprintError(BrickworkError):
    """A blueprint file is malformed: the message reads `file:line:col: what is wrong`."""

    exit_code = 2

    def __init__(self, source: str, line: int, col: int, what: str) -> None:
        super().__init__(f"{source}:{line}:{col}: {what}")
        self.source = source
        self.line = line
        self.col = col
        self.what = what


class PlanningError(BrickworkError):
    """A wall cannot be planned with the given settings (e.g. a brick no stand reaches)."""

    exit_code = 2
