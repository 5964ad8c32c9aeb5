"""Planner exceptions. Both subclass builtins so the planner stays free of `herodb`;
the server maps PlannerInputError to INVALID_ARGUMENT and PlanDeadline to DEADLINE_EXCEEDED."""
from __future__ import annotations


class PlannerInputError(ValueError):
    """A bad argument; `argument` names it."""

    def __init__(self, argument: str, message: str) -> None:
        super().__init__(f"{argument}: {message}")
        self.argument = argument


class PlanDeadline(TimeoutError):
    """The search passed the caller's `deadline` (a `time.monotonic()` value)."""
