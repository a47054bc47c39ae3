"""One status vocabulary: every per-lane code the library reports, with its value, name and message.

This module is the only place a status value is typed (diffrax's ``RESULTS``
habit: codes are data, their messages live next to them). Six families, each
a ``Family`` (a tuple of ``Code`` in increasing value, with the codes also
reachable by name, ``LANE_STATUS.nonfinite.value``):

* ``LANE_STATUS`` (bits): ``State.status``, set by the stepping layer's guard;
* ``TRIM_STATUS`` (codes): the outcome of each trim point, and ``TRIM_LIMITS``
  (bits): the bounds an infeasible trim ran into;
* ``EVENTS`` (bits): Monte Carlo events per lane (``jaxflight.montecarlo``);
* ``OUTCOMES`` (codes): the one-word outcome of a recorded lane, a larger
  value more severe (``jaxflight.export.recording``);
* ``TERMINATIONS`` (bits): why a Brax environment episode ended (``jaxflight.envs``).

"nonfinite" means one thing in every family: a NaN or inf reached the lane,
which the stepping layer's guard (or the trim's residual check) then stopped.
Its value differs per family because each family is its own enumeration;
compare a value only with its own family's codes. In the families fed by
``State.status`` (``EVENTS``, ``OUTCOMES``, ``TERMINATIONS``) it is raised by
a non-zero ``State.status``: the guard's ``invalid_dt`` bit is not reachable
there, because those callers validate dt on the host.

Values are part of the file formats (``results.npz``, ``summary.json``, trim
CSVs): never renumber a code.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Code(NamedTuple):
    """One status code: its value (a bit, or an enumeration value), name and message."""

    value: int
    name: str
    message: str


_ATTRIBUTES = ("title", "bits", "empty")  # a Family's own attributes, never code names


class Family(tuple):
    """An enumeration of ``Code``: a tuple in increasing value, codes also as attributes by name.

    Args:
      title: what the family describes (for messages).
      codes: the ``Code`` entries; values unique, names unique identifiers.
      bits: True when values are single bits combined with bitwise or, False
        for an enumeration (one value per lane).
      empty: the text ``describe`` gives a bit value with no bit set.
    """

    def __new__(cls, title: str, codes, *, bits: bool, empty: str = "ok"):
        codes = tuple(sorted(codes))
        values = [c.value for c in codes]
        labels = [c.name for c in codes]
        if len(set(values)) != len(values) or len(set(labels)) != len(labels):
            raise ValueError(f"status family {title!r}: values and names must be unique")
        if bits and any(v <= 0 or v & (v - 1) for v in values):
            raise ValueError(f"status family {title!r}: every value of a bit family must be one bit")
        if any(not c.message or not c.name.isidentifier() or hasattr(Family, c.name) or c.name in _ATTRIBUTES
               for c in codes):
            raise ValueError(f"status family {title!r}: every code needs an identifier name and a message")
        self = super().__new__(cls, codes)
        self.title, self.bits, self.empty = title, bits, empty
        return self

    def __getattr__(self, name: str) -> Code:
        for c in self:
            if c.name == name:
                return c
        raise AttributeError(f"{self.title} has no code {name!r}; codes: {', '.join(c.name for c in self)}")

    def __reduce__(self):
        return _family, (self.title, tuple(self), self.bits, self.empty)

    @property
    def values(self) -> tuple:
        """The values, increasing."""
        return tuple(c.value for c in self)

    def names(self) -> dict:
        """{value: name}."""
        return {c.value: c.name for c in self}

    def messages(self) -> dict:
        """{name: message}."""
        return {c.name: c.message for c in self}

    def describe(self, value, *, empty: str | None = None) -> str:
        """Text of one value: the comma-separated names of its bits (``empty``, default the
        family's, when none is set) for a bit family, the code's name for an enumeration."""
        value = int(value)
        if not self.bits:
            return self.names().get(value, f"unknown({value})")
        set_names = [c.name for c in self if value & c.value]
        unknown = value & ~sum(self.values)
        if unknown:
            set_names.append(f"unknown({unknown})")
        return ", ".join(set_names) if set_names else (self.empty if empty is None else empty)


LANE_STATUS = Family("lane status bits (State.status)", (
    Code(1, "nonfinite", "a step produced NaN/inf; the lane is frozen at its last finite state"),
    Code(2, "invalid_dt", "dt <= 0 or not finite; the lane is not advanced"),
    Code(4, "nonfinite_input", "the state, controls or wind given were not finite; the lane is frozen"),
), bits=True)

TRIM_STATUS = Family("trim status (TrimResult.status)", (
    Code(0, "converged", "max |residual| < tol"),
    Code(1, "infeasible", "no steady solution inside the limits; the limit bits say which bound was hit"),
    Code(2, "max_iterations", "out of iterations (or stalled progress) with no bound active"),
    Code(3, "nonfinite", "bad input, or the residual turned non-finite"),
), bits=False)

TRIM_LIMITS = Family("trim limit bits (TrimResult.limits)", (
    Code(1, "stall", "alpha at the wing's positive critical angle: below the stall speed for this condition"),
    Code(2, "negative_stall", "alpha at the wing's negative critical angle"),
    Code(4, "throttle_full", "needs more than full throttle"),
    Code(8, "throttle_idle", "needs less than idle (negative) thrust"),
    Code(16, "elevator_full_up", "needs more than full up (trailing edge up, -1) elevator"),
    Code(32, "elevator_full_down", "needs more than full down (+1) elevator"),
    Code(64, "aileron_saturated", "aileron saturated"),
    Code(128, "rudder_saturated", "rudder saturated"),
    Code(256, "sideslip_limit", "sideslip at +-45 deg"),
    Code(512, "bank_limit", "bank at +-80 deg (turn-rate mode)"),
), bits=True, empty="not trimmed")

EVENTS = Family("Monte Carlo event bits", (
    Code(1, "ground", "below the ground altitude (ground contact)"),
    Code(2, "stall", "a main-wing element past its critical angle of attack"),
    Code(4, "load_factor", "body-z load factor outside the scenario's limits"),
    Code(8, "nonfinite", "the lane's state turned non-finite (frozen and flagged in State.status)"),
), bits=True)

OUTCOMES = Family("recorded lane outcomes (larger: more severe)", (
    Code(0, "nominal", "no event"),
    Code(1, "stall", "stalled (and nothing more severe)"),
    Code(2, "load_factor", "load factor outside the limits (and nothing more severe)"),
    Code(3, "ground", "hit the ground"),
    Code(4, "nonfinite", "the lane turned non-finite (a non-zero State.status)"),
), bits=False)

TERMINATIONS = Family("Brax episode terminations", (
    Code(1, "ground", "ground contact"),
    Code(2, "stall_spin", "stalled while rotating faster than the spin rate, or stalled too long"),
    Code(4, "out_of_box", "left the flight box (or the task's own limit)"),
    Code(8, "nonfinite", "the simulator flagged the lane (a non-zero State.status)"),
    Code(16, "finished", "the task is complete (every waypoint captured)"),
), bits=True)

FAMILIES = (LANE_STATUS, TRIM_STATUS, TRIM_LIMITS, EVENTS, OUTCOMES, TERMINATIONS)


def _family(title, codes, bits, empty):  # unpickling
    return Family(title, codes, bits=bits, empty=empty)


def names(family: Family) -> dict:
    """{value: name} of a family."""
    return family.names()


def messages(family: Family) -> dict:
    """{name: message} of a family."""
    return family.messages()


def bit_values(family: Family) -> tuple:
    """The values of a family, in increasing order (what counts of lanes per bit iterate over)."""
    return family.values


def describe(family: Family, value: int) -> str:
    """Text of ``value`` in ``family``: the names of its bits, or the code's name (``Family.describe``)."""
    return family.describe(value)


def describe_trim(status, limits) -> np.ndarray:
    """Text of trim lanes, e.g. ``"infeasible: stall, elevator_full_up"``.

    Args:
      status: (...) ``TRIM_STATUS`` codes; limits: (...) ``TRIM_LIMITS`` bits.
    Returns:
      (...) object array of strings.
    """
    status, limits = np.asarray(status), np.asarray(limits)
    out = np.empty(status.shape, dtype=object)
    for idx in np.ndindex(status.shape):
        text = TRIM_STATUS.describe(status[idx])
        bits = TRIM_LIMITS.describe(limits[idx], empty="")
        out[idx] = text + (": " + bits if bits else "")
    return out


__all__ = ["Code", "EVENTS", "FAMILIES", "Family", "LANE_STATUS", "OUTCOMES", "TERMINATIONS", "TRIM_LIMITS",
           "TRIM_STATUS", "bit_values", "describe", "describe_trim", "messages", "names"]
