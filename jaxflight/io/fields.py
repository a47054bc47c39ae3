"""Typed field access for the files users hand us, with one error shape.

Every reader of user data (aircraft files, Monte Carlo scenarios, flight
records) reports a problem as a ``FieldError``: the source (file or record),
the field (or channel) and what is wrong with the fix, e.g.
``bourg.toml: field 'elements.wing.area': must be > 0, got -1.0``. The readers
subclass it (``AircraftFileError``, ``ScenarioError``, ``RecordFileError``) so
callers can catch one kind of file, or all of them with ``FieldError``.

``FieldChecker`` reads the values of a parsed TOML table and raises the
reader's error class with the field's full path.
"""

from __future__ import annotations

import math

import numpy as np


class FieldError(ValueError):
    """A problem in a user file; the message names the source, the field and the fix.

    Attributes:
      source: the file (or record) name; field: the field's full path;
      problem: what is wrong, and how to fix it.
    """

    #: what the message calls a field ("field", or "channel" for flight records).
    noun = "field"

    def __init__(self, source: str, field: str, problem: str):
        self.source, self.field, self.problem = source, field, problem
        super().__init__(f"{source}: {self.noun} '{field}': {problem}")


class FieldChecker:
    """Typed field access on parsed TOML tables that raises ``error`` with the field's full path.

    Args:
      source: the file name used in messages.
      error: the ``FieldError`` subclass to raise.

    Each accessor takes the parent table, the key and ``where`` (the path of
    the parent, ending in "." or empty), so messages name ``where + key``.
    """

    def __init__(self, source: str, error: type[FieldError] = FieldError):
        self.source, self.error = source, error

    def fail(self, field: str, problem: str):
        """Raise ``error(source, field, problem)``."""
        raise self.error(self.source, field, problem)

    def known(self, table: dict, allowed: set, where: str):
        """Reject keys of ``table`` outside ``allowed``."""
        for key in table:
            if key not in allowed:
                self.fail(f"{where}{key}", f"unknown field; allowed here: {', '.join(sorted(allowed))}")

    def table(self, parent: dict, key: str, where: str, required: bool = True) -> dict:
        """The sub-table ``parent[key]`` ({} when absent and not required)."""
        if key not in parent:
            if required:
                self.fail(f"{where}{key}", "missing; add the table")
            return {}
        value = parent[key]
        if not isinstance(value, dict):
            self.fail(f"{where}{key}", f"must be a table, got {type(value).__name__}")
        return value

    def string(self, parent: dict, key: str, where: str, default: str | None = None) -> str:
        """A string (``default`` when absent; required when ``default`` is None)."""
        if key not in parent:
            if default is None:
                self.fail(f"{where}{key}", "missing; add a string")
            return default
        value = parent[key]
        if not isinstance(value, str):
            self.fail(f"{where}{key}", f"must be a string, got {type(value).__name__} {value!r}")
        return value

    def boolean(self, parent: dict, key: str, where: str, default: bool) -> bool:
        """A TOML boolean."""
        value = parent.get(key, default)
        if not isinstance(value, bool):
            self.fail(f"{where}{key}", f"must be true or false, got {value!r}")
        return value

    def number(self, parent: dict, key: str, where: str, default: float | None = None,
               positive: bool = False, nonnegative: bool = False) -> float:
        """A finite number (int or float, never bool), optionally > 0 or >= 0."""
        if key not in parent:
            if default is None:
                self.fail(f"{where}{key}", "missing; add a number")
            return float(default)
        value = parent[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(f"{where}{key}", f"must be a number, got {type(value).__name__} {value!r}")
        value = float(value)
        if not math.isfinite(value):
            self.fail(f"{where}{key}", f"must be finite, got {value}")
        if positive and value <= 0:
            self.fail(f"{where}{key}", f"must be > 0, got {value}")
        if nonnegative and value < 0:
            self.fail(f"{where}{key}", f"must be >= 0, got {value}")
        return value

    def vector(self, parent: dict, key: str, where: str, length: int | None = None,
               default: list | None = None, nonnegative: bool = False) -> np.ndarray:
        """A non-empty list of finite numbers as a float64 array (of ``length`` entries if given)."""
        if key not in parent:
            if default is None:
                self.fail(f"{where}{key}", "missing; add a list of numbers")
            return np.asarray(default, np.float64)
        value = parent[key]
        if not isinstance(value, list) or not value:
            self.fail(f"{where}{key}", f"must be a non-empty list of numbers, got {value!r}")
        for i, v in enumerate(value):
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                self.fail(f"{where}{key}[{i}]", f"must be a number, got {type(v).__name__} {v!r}")
            if not math.isfinite(float(v)):
                self.fail(f"{where}{key}[{i}]", f"must be finite, got {v}")
            if nonnegative and v < 0:
                self.fail(f"{where}{key}[{i}]", f"must be >= 0, got {v}")
        if length is not None and len(value) != length:
            self.fail(f"{where}{key}", f"must have {length} entries, got {len(value)}")
        return np.asarray(value, np.float64)


__all__ = ["FieldChecker", "FieldError"]
