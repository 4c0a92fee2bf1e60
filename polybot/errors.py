"""The one error family of the project.

Every error a user can cause derives from `PolybotError`, so callers (the CLI, the web layer)
can catch one type and show its message. Messages say what was wrong and what is valid.
"""

from __future__ import annotations

from collections.abc import Iterable


class PolybotError(Exception):
    """Base class of every error the library raises on purpose."""


class UnknownNameError(PolybotError, KeyError):
    """A name (robot, task, controller, ...) that is not registered.

    Subclasses `KeyError` too, so code written against a mapping keeps working.
    """

    def __init__(self, kind: str, name: object, valid: Iterable[str]) -> None:
        self.kind = kind
        self.name = name
        self.valid = list(valid)
        shown = ", ".join(self.valid) if self.valid else "(none registered)"
        # "valid robots: …" reads well for a plain noun; a phrase ("variant of shelf") cannot
        # be pluralised by adding an s, so it gets "valid: …".
        label = f"valid {kind}s" if " " not in kind else "valid"
        super().__init__(f"unknown {kind} {name!r}; {label}: {shown}")

    def __str__(self) -> str:  # KeyError would otherwise repr() the message
        return str(self.args[0])


class InvalidActionError(PolybotError, ValueError):
    """An action that is not a finite 7-vector in [-1, 1]; nothing reached the simulator."""


class InvalidArgumentError(PolybotError, ValueError):
    """An argument out of its documented range."""
