"""One status vocabulary: every per-lane code the library reports, with its name and message.

Four families (diffrax's ``RESULTS`` habit: codes are data, messages live next to them):

* ``LANE_STATUS``: bits of ``State.status`` (the stepping layer's guard);
* ``TRIM_STATUS``: the code of each trim point, and ``TRIM_LIMITS``: bits of the
  bounds an infeasible trim ran into;
* ``EVENTS``: Monte Carlo event bits (``jaxflight.montecarlo``);
* ``TERMINATIONS``: why a Brax environment episode ended (``jaxflight.envs``).

Each family is a tuple of ``Code``; ``describe(family, value)`` turns a value
(bits or a code) into names, and ``bit_values(family)`` gives the bits a count
of lanes per bit iterates over (never ``range(3)``).
"""

from __future__ import annotations

from typing import NamedTuple


class Code(NamedTuple):
    """One status code: its value (a bit, or an enumeration value), name and message."""

    value: int
    name: str
    message: str


LANE_STATUS = (
    Code(1, "nonfinite", "a step produced NaN/inf; the lane is frozen at its last finite state"),
    Code(2, "invalid_dt", "dt <= 0 or not finite; the lane is not advanced"),
    Code(4, "nonfinite_input", "the state, controls or wind given were not finite; the lane is frozen"),
)

TRIM_STATUS = (
    Code(0, "converged", "max |residual| < tol"),
    Code(1, "infeasible", "no steady solution inside the limits; the limit bits say which bound was hit"),
    Code(2, "max_iterations", "out of iterations (or stalled progress) with no bound active"),
    Code(3, "nonfinite", "bad input, or the residual turned non-finite"),
)

TRIM_LIMITS = (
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
)

EVENTS = (
    Code(1, "ground", "below the ground altitude (ground contact)"),
    Code(2, "stall", "a main-wing element past its critical angle of attack"),
    Code(4, "load_factor", "body-z load factor outside the scenario's limits"),
    Code(8, "nonfinite", "the lane's state turned non-finite (frozen and flagged)"),
)

TERMINATIONS = (
    Code(1, "ground", "ground contact"),
    Code(2, "stall_spin", "stalled while rotating faster than the spin rate, or stalled too long"),
    Code(4, "out_of_box", "left the flight box (or the task's own limit)"),
    Code(8, "nonfinite", "the simulator flagged the lane"),
)


def names(family) -> dict:
    """{value: name} of a family."""
    return {c.value: c.name for c in family}


def messages(family) -> dict:
    """{name: message} of a family."""
    return {c.name: c.message for c in family}


def bit_values(family) -> tuple:
    """The values of a family of bits, in increasing order."""
    return tuple(sorted(c.value for c in family))


def describe(family, value: int, *, bits: bool = True) -> str:
    """Names of the bits set in ``value`` (``bits``), or the name of the code ``value``; "ok" for no bits."""
    value = int(value)
    if not bits:
        return names(family).get(value, f"unknown({value})")
    set_names = [c.name for c in family if value & c.value]
    return ", ".join(set_names) if set_names else "ok"


__all__ = ["Code", "EVENTS", "LANE_STATUS", "TERMINATIONS", "TRIM_LIMITS", "TRIM_STATUS", "bit_values", "describe",
           "messages", "names"]
