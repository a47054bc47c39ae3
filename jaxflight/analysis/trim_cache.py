"""Level-flight trim points for the features that need one, from the one solver, cached.

Autopilot feed-forward, Monte Carlo scenario defaults ("trim" in a scenario
file), the Brax environments' action offsets and the identification
manoeuvres all start from the level trim of the aircraft they fly. None of
them types a number: they call ``level_trim``, which solves with
``jaxflight.trim`` (float64 on the host) and caches the result per aircraft
(a fingerprint of its arrays and names) and condition, so changing the plane
(mass +10 %, a new file) changes every feature's trim with it.
"""

from __future__ import annotations

import functools
import hashlib
from typing import NamedTuple

import jax
import numpy as np

from jaxflight.control.autopilot import AutopilotGains
from jaxflight.core.aircraft import Aircraft


class LevelTrim(NamedTuple):
    """Wings-level, unaccelerated flight of one aircraft (host floats).

    Attributes:
      airspeed: [m/s]; altitude: [m]; flap: held flap setting [-1, 1].
      throttle: [0, 1]; elevator: [-1, 1] (+ trailing edge down).
      pitch: pitch attitude theta [rad] (= angle of attack in level flight).
      alpha: body angle of attack [rad].
      residual: max |r| of the solution [m/s^2, rad/s^2].
    """

    airspeed: float
    altitude: float
    flap: float
    throttle: float
    elevator: float
    pitch: float
    alpha: float
    residual: float


class TrimError(ValueError):
    """The aircraft has no level trim at the asked condition."""


def aircraft_fingerprint(aircraft: Aircraft) -> str:
    """A hex digest of every array and static field of ``aircraft`` (equal aircraft, equal digest)."""
    h = hashlib.sha256()
    leaves, treedef = jax.tree_util.tree_flatten(aircraft)
    h.update(repr(treedef).encode())
    for leaf in leaves:
        a = np.asarray(leaf, np.float64)
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def level_trim(aircraft: Aircraft, airspeed: float, altitude: float, flap: float = 0.0) -> LevelTrim:
    """The level trim of ``aircraft`` at (airspeed [m/s], altitude [m], flap), solved once and cached.

    Raises:
      TrimError: when the solver finds no converged level trim (the message says why).
    """
    if isinstance(jax.tree_util.tree_leaves(aircraft)[0], jax.core.Tracer):
        raise TypeError("level_trim needs a concrete aircraft (call it outside jit / vmap)")
    return _solve(aircraft_fingerprint(aircraft), _Frozen(aircraft), float(airspeed), float(altitude), float(flap))


class _Frozen:
    """Carries the aircraft through the cache without being part of its key."""

    def __init__(self, aircraft):
        self.aircraft = aircraft

    def __hash__(self):
        return 0

    def __eq__(self, other):
        return isinstance(other, _Frozen)


@functools.lru_cache(maxsize=256)
def _solve(fingerprint: str, frozen: _Frozen, airspeed: float, altitude: float, flap: float) -> LevelTrim:
    from jaxflight.analysis.trimming import trim

    with jax.enable_x64(True):
        aircraft = jax.tree_util.tree_map(lambda x: np.asarray(x, np.float64), frozen.aircraft)
        result = trim(aircraft, airspeed, altitude, flap=flap)
        status = result.describe()
        point = LevelTrim(airspeed, altitude, flap, float(result.controls.throttle), float(result.controls.elevator),
                          float(result.pitch), float(result.alpha), float(result.residual))
    if not bool(np.asarray(result.converged)):
        raise TrimError(f"{getattr(frozen.aircraft, 'name', 'aircraft')}: no level trim at {airspeed} m/s, "
                        f"{altitude} m (flap {flap}): {status}; choose a condition inside the flight envelope "
                        "(jaxflight trim --help maps it)")
    return point


def trimmed_gains(aircraft, airspeed: float, altitude: float, **overrides) -> AutopilotGains:
    """``AutopilotGains`` whose feed-forward is the level trim of ``aircraft`` at (airspeed, altitude).

    The trim comes from the one solver (``level_trim``, cached per aircraft and condition);
    ``overrides`` set any gain (SI, radians).
    """
    point = level_trim(aircraft, airspeed, altitude)
    values = {"trim_throttle": point.throttle, "trim_elevator": point.elevator, "trim_pitch": point.pitch}
    values.update(overrides)
    return AutopilotGains(**values)


__all__ = ["LevelTrim", "TrimError", "aircraft_fingerprint", "level_trim", "trimmed_gains"]

