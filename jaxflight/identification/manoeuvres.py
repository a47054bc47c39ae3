"""Identification manoeuvres: doublets and 3-2-1-1 inputs from a trimmed level-flight state.

A *doublet* is a pulse of +A for ``width`` seconds followed by -A for the same
time; a *3-2-1-1* (Koehler, DFVLR, 1977; Jategaonkar, "Flight Vehicle System
Identification", 2006, sec. 2.5) is +A, -A, +A, -A held for 3, 2, 1 and 1
units of ``unit`` seconds, a broadband input that excites the short period
and phugoid (elevator) or the Dutch roll and roll subsidence (aileron, rudder).

Inputs are added to the trim controls; throttle stays in [0, 1] and the
surfaces in [-1, 1] (clipped).

Manoeuvres start from a level trim of the one solver (``jaxflight.trim``: a
``TrimResult`` of one point).
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np

from jaxflight.core.state import State
from jaxflight.identification.records import CONTROL_CHANNELS

KINDS = ("doublet", "3211", "step", "none")


# ----------------------------------------------------------------------------- input signals


def doublet(time, *, start: float = 1.0, width: float = 0.5, amplitude: float = 1.0) -> np.ndarray:
    """+amplitude over [start, start + width), -amplitude over the next ``width`` seconds, else 0.

    Args:
      time: (T,) sample times [s].
    Returns:
      (T,) input.
    """
    t = np.asarray(time, np.float64) - start
    return amplitude * (((t >= 0) & (t < width)).astype(float) - ((t >= width) & (t < 2 * width)).astype(float))


def three_two_one_one(time, *, start: float = 1.0, unit: float = 0.3, amplitude: float = 1.0) -> np.ndarray:
    """The 3-2-1-1 input: +A for 3 units, -A for 2, +A for 1, -A for 1 (unit [s]), else 0.

    Args:
      time: (T,) sample times [s].
    Returns:
      (T,) input.
    """
    t = (np.asarray(time, np.float64) - start) / unit
    out = np.zeros_like(t)
    for lo, hi, sign in ((0, 3, 1.0), (3, 5, -1.0), (5, 6, 1.0), (6, 7, -1.0)):
        out = np.where((t >= lo) & (t < hi), sign, out)
    return amplitude * out


def step_input(time, *, start: float = 1.0, amplitude: float = 1.0) -> np.ndarray:
    """amplitude from ``start`` on, else 0."""
    return amplitude * (np.asarray(time, np.float64) >= start).astype(float)


def input_signal(kind: str, time, **kwargs) -> np.ndarray:
    """One of ``KINDS`` ("doublet", "3211", "step", "none") on the sample times ``time``."""
    if kind == "doublet":
        return doublet(time, **kwargs)
    if kind == "3211":
        return three_two_one_one(time, **kwargs)
    if kind == "step":
        kwargs.pop("width", None)
        kwargs.pop("unit", None)
        return step_input(time, **kwargs)
    if kind == "none":
        return np.zeros(np.shape(time))
    raise ValueError(f"unknown manoeuvre kind {kind!r}; use one of {', '.join(KINDS)}")


class Manoeuvre(NamedTuple):
    """A manoeuvre ready to fly.

    Attributes:
      name: e.g. "elevator_3211".
      state: the trimmed initial ``State``.
      controls: (T, 5) controls in ``CONTROL_CHANNELS`` order (trim + input).
      time: (T,) sample times [s] from 0.
      dt: sample interval [s].
    """

    name: str
    state: State
    controls: np.ndarray
    time: np.ndarray
    dt: float


def manoeuvre(trim, control: str, kind: str = "doublet", *, amplitude: float = 0.1, duration: float = 8.0,
              dt: float = 0.05, start: float = 1.0, width: float = 0.5, unit: float = 0.3,
              name: str | None = None) -> Manoeuvre:
    """Trim controls plus one input on one control.

    Args:
      trim: a ``jaxflight.TrimResult`` of one point (``jaxflight.trim(aircraft, airspeed, altitude)``).
      control: one of ``CONTROL_CHANNELS``.
      kind: "doublet" (``width`` [s] per half), "3211" (``unit`` [s]), "step" or "none".
      amplitude: in the control's normalised unit.
      duration: record length [s]; dt: sample interval [s].
      start: input start time [s].
    """
    if control not in CONTROL_CHANNELS:
        raise ValueError(f"unknown control {control!r}; use one of {', '.join(CONTROL_CHANNELS)}")
    n = int(round(duration / dt)) + 1
    time = np.arange(n) * dt
    base = np.array([float(getattr(trim.controls, c)) for c in CONTROL_CHANNELS])
    u = np.tile(base, (n, 1))
    i = CONTROL_CHANNELS.index(control)
    extra = {"doublet": {"width": width}, "3211": {"unit": unit}}.get(kind, {})
    u[:, i] += input_signal(kind, time, start=start, amplitude=amplitude, **extra)
    u[:, 0] = np.clip(u[:, 0], 0.0, 1.0)
    u[:, 1:] = np.clip(u[:, 1:], -1.0, 1.0)
    return Manoeuvre(name or f"{control}_{kind}", trim.state, u, time, float(dt))


#: a default identification set: (control, kind, amplitude, width or unit [s]),
#: sized for the default plane (finite-wing tail, propeller; trim at 45 m/s has throttle 0.48,
#: elevator -0.11): with half these amplitudes (the pre-finite-wing set) the fit's reported
#: sigma on the tail's and fin's C_L scales was about twice as large.
DEFAULT_SET = (
    ("elevator", "3211", 0.3, 0.3),
    ("aileron", "doublet", 0.3, 0.5),
    ("rudder", "doublet", 0.6, 0.6),
    ("throttle", "doublet", 0.45, 1.5),
)


def identification_set(trim, *, spec: Sequence[tuple] = DEFAULT_SET, duration: float = 8.0, dt: float = 0.05,
                       start: float = 1.0) -> list[Manoeuvre]:
    """One manoeuvre per entry of ``spec`` ((control, kind, amplitude, width_or_unit)), all from ``trim``."""
    out = []
    for control, kind, amplitude, length in spec:
        kw = {"unit": length} if kind == "3211" else {"width": length}
        out.append(manoeuvre(trim, control, kind, amplitude=amplitude, duration=duration, dt=dt, start=start, **kw))
    return out


#: the output channels of ``synthetic_records`` by default (a full flight-test instrumentation).
SYNTHETIC_CHANNELS = ("airspeed", "altitude", "alpha", "beta", "roll", "pitch", "heading", "p", "q", "r",
                      "ax", "ay", "az")


def synthetic_records(aircraft, truth: dict | None = None, *, groups="auto", airspeed: float = 45.0,
                      altitude: float = 1000.0, duration: float = 8.0, dt: float = 0.05,
                      channels: Sequence[str] = SYNTHETIC_CHANNELS, noise: dict | None = None, seed: int = 0,
                      substeps: int = 2, integrator: str = "euler", spec: Sequence[tuple] = DEFAULT_SET):
    """Flight records of a "true" aircraft flying the identification set, with sensor noise.

    Args:
      aircraft: the nominal ``Aircraft``.
      truth: parameter label -> true value (``identification.fitting.apply_parameters``); None: the nominal aircraft.
      groups: element groups the labels refer to.
      airspeed, altitude: the trim condition [m/s], [m]; duration, dt: per record [s].
      channels, noise: recorded outputs and their 1-sigma noise (default ``records.TYPICAL_NOISE``).
      seed: noise seed (record i uses seed * 1000 + i).
      substeps, integrator: the simulator settings (use the fit's for an exact model class).
      spec: the manoeuvres (see ``DEFAULT_SET``).
    Returns:
      (records, true_aircraft): a list of ``FlightRecord`` and the aircraft that flew them.
    Raises:
      ValueError: the true aircraft has no level trim at ``airspeed``.
    """
    from jaxflight.identification.fitting import apply_parameters
    from jaxflight.identification.records import simulate_record

    true_ac = apply_parameters(aircraft, truth, groups=groups) if truth else aircraft
    from jaxflight.analysis.trimming import trim as solve_trim

    trim = solve_trim(true_ac, airspeed, altitude)
    if not bool(trim.converged):
        raise ValueError(f"no level trim at {airspeed} m/s ({trim.describe()}); choose another airspeed")
    ms = identification_set(trim, spec=spec, duration=duration, dt=dt)
    records = [simulate_record(true_ac, m.state, m.controls, m.dt, channels=channels, noise=noise, substeps=substeps,
                               integrator=integrator, seed=1000 * seed + i, name=m.name) for i, m in enumerate(ms)]
    return records, true_ac
