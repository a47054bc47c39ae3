"""Monte Carlo scenarios, the schema: frozen dataclasses, one per TOML table.

The TOML reader is ``toml_reader`` and the writer ``toml_writer`` (this package).

A scenario says which aircraft flies, how its initial condition and its
parameters are dispersed, how it is controlled, in what air, for how long,
which per-lane events stop or flag a lane, and which outputs are gathered.
Files are untrusted input: parsed with ``tomllib`` and checked field by field
on the host; every problem raises a ``ScenarioError`` naming the file and the
field (``initial.altitude.std: must be >= 0, got -3.0``).

Numbers that may vary per lane are *distributions*, written as a number (a
constant) or an inline table::

    altitude = 1000.0                                            # constant
    altitude = { dist = "normal", mean = 1000.0, std = 30.0 }    # normal
    altitude = { dist = "normal", mean = 1000.0, std = 30.0, low = 900.0, high = 1100.0 }  # truncated
    altitude = { dist = "uniform", low = 950.0, high = 1050.0 }  # uniform

Units are SI; fields whose names end in ``_deg`` / ``_deg_s`` are degrees /
degrees per second. ``jaxflight/data/default_scenario.toml`` is a complete,
commented example; ``Scenario()`` is a calm, undispersed baseline.
"""

# ruff: noqa: RUF009  (Dist instances are frozen: sharing them as dataclass defaults is safe)
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from jaxflight.control.autopilot import ANGLE_FIELDS, AutopilotGains
from jaxflight.core import status
from jaxflight.io.aircraft_file import AircraftFileError
from jaxflight.io.fields import FieldError

DATA_DIR = Path(__file__).resolve().parents[2] / "data"
DEFAULT_SCENARIO_PATH = DATA_DIR / "default_scenario.toml"
CONTROL_NAMES = ("throttle", "aileron", "elevator", "rudder", "flap")
EVENT_NAMES = tuple(c.name for c in sorted(status.EVENTS))  #: in bit order; messages in ``jaxflight.core.status``
EVENT_ACTIONS = ("stop", "flag")

#: Outputs that can be gathered, with their unit and default histogram range.
OUTPUTS = {
    "altitude": ("m", (0.0, 3000.0)),
    "altitude_error": ("m", (-200.0, 200.0)),
    "airspeed": ("m/s", (0.0, 120.0)),
    "airspeed_error": ("m/s", (-30.0, 30.0)),
    "vertical_speed": ("m/s", (-40.0, 40.0)),
    "roll_deg": ("deg", (-180.0, 180.0)),
    "pitch_deg": ("deg", (-90.0, 90.0)),
    "heading_deg": ("deg", (-180.0, 180.0)),
    "alpha_deg": ("deg", (-30.0, 30.0)),
    "load_factor": ("g", (-3.0, 6.0)),
    "max_load_factor": ("g", (-3.0, 6.0)),
    "min_load_factor": ("g", (-3.0, 6.0)),
    "distance": ("m", (0.0, 20000.0)),
    "throttle": ("1", (0.0, 1.0)),
    "elevator": ("1", (-1.0, 1.0)),
    "aileron": ("1", (-1.0, 1.0)),
    "roll_rate_deg_s": ("deg/s", (-90.0, 90.0)),
    "pitch_rate_deg_s": ("deg/s", (-90.0, 90.0)),
}


class ScenarioError(FieldError):
    """A problem in a scenario; the message names the source, the field and the fix."""


def steps_per_update(rate: float, dt: float) -> int:
    """Physics steps of dt [s] in one period of an update rate [Hz] (a whole number >= 1).

    Raises ValueError (saying which rates would do) when ``1 / rate`` is not a whole number
    of steps; the scenario reader turns that into a ``ScenarioError`` naming the field.
    """
    if not (rate > 0 and math.isfinite(rate)):
        raise ValueError(f"must be a rate > 0 [Hz], got {rate}")
    physics = 1.0 / dt
    ratio = physics / rate
    k = round(ratio)
    if k < 1 or abs(ratio - k) > 1e-6 * max(1.0, ratio):
        hint = ", ".join(f"{physics / j:g}" for j in range(1, 6))
        raise ValueError(f"the period 1 / {rate:g} Hz = {1.0 / rate:g} s must be a whole number of physics steps "
                         f"(dt = {dt:g} s: {ratio:g} steps); use {physics:g} Hz / k, e.g. {hint}, ...")
    return k


# ----------------------------------------------------------------------------------------------
# distributions


@dataclass(frozen=True)
class Dist:
    """A per-lane distribution of one number.

    kind: "constant" (``a`` is the value), "normal" (mean ``a``, std ``b``,
    optionally truncated to [low, high]) or "uniform" (on [a, b]).
    """

    kind: str = "constant"
    a: float = 0.0
    b: float = 0.0
    low: float = -math.inf
    high: float = math.inf
    #: True: "trim" was given for the value (constant) or the mean (normal): the draw is the
    #: aircraft's level trim (``jaxflight.analysis.trim_cache``) plus ``a``; see ``resolve_trim``.
    from_trim: bool = False

    @staticmethod
    def trim(std: float = 0.0) -> Dist:
        """The level-trim value of the quantity (normal about it when ``std`` > 0)."""
        return Dist("normal" if std else "constant", 0.0, float(std), from_trim=True)

    def at_trim(self, value: float) -> Dist:
        """This distribution with its trim-relative centre placed at ``value``."""
        if not self.from_trim:
            return self
        return dataclasses.replace(self, a=self.a + float(value), from_trim=False)

    @staticmethod
    def constant(value: float) -> Dist:
        return Dist("constant", float(value))

    @staticmethod
    def normal(mean: float, std: float, low: float = -math.inf, high: float = math.inf) -> Dist:
        return Dist("normal", float(mean), float(std), float(low), float(high))

    @staticmethod
    def uniform(low: float, high: float) -> Dist:
        return Dist("uniform", float(low), float(high))

    @property
    def is_constant(self) -> bool:
        return self.kind == "constant" or (self.kind == "normal" and self.b == 0.0) or \
            (self.kind == "uniform" and self.a == self.b)

    @property
    def mean(self) -> float:
        """The nominal value (mean of an untruncated normal, midpoint of a uniform)."""
        if self.kind == "uniform":
            return 0.5 * (self.a + self.b)
        if self.kind == "normal":
            return min(max(self.a, self.low), self.high)
        return self.a

    def to_toml_value(self):
        if self.from_trim:
            return "trim" if self.kind == "constant" else {"dist": "normal", "mean": "trim", "std": self.b}
        if self.kind == "constant":
            return self.a
        if self.kind == "uniform":
            return {"dist": "uniform", "low": self.a, "high": self.b}
        out = {"dist": "normal", "mean": self.a, "std": self.b}
        if math.isfinite(self.low):
            out["low"] = self.low
        if math.isfinite(self.high):
            out["high"] = self.high
        return out


C = Dist.constant
#: Controls a scenario may set to "trim".
TRIM_CONTROLS = ("throttle", "elevator")


# ----------------------------------------------------------------------------------------------
# sections


@dataclass(frozen=True)
class Simulation:
    """duration [s], dt [s], integrator, record_interval [s] (statistics and samples; a multiple of dt)."""

    duration: float = 60.0
    dt: float = 0.01
    integrator: str = "euler"
    record_interval: float = 1.0

    @property
    def steps(self) -> int:
        return round(self.duration / self.dt)

    @property
    def record_every(self) -> int:
        return round(self.record_interval / self.dt)


@dataclass(frozen=True)
class InitialConditions:
    """Initial condition distributions: altitude [m], airspeed [m/s], attitude [deg], aerospace rates [deg/s]."""

    altitude: Dist = C(1000.0)
    airspeed: Dist = C(55.0)
    roll_deg: Dist = C(0.0)
    pitch_deg: Dist = Dist.trim()
    heading_deg: Dist = C(0.0)
    flight_path_angle_deg: Dist = C(0.0)
    roll_rate_deg_s: Dist = C(0.0)
    pitch_rate_deg_s: Dist = C(0.0)
    yaw_rate_deg_s: Dist = C(0.0)


@dataclass(frozen=True)
class ElementDispersion:
    """Per-element table and incidence dispersions for a group of elements.

    elements: element names (or ("all",)); cl/cd: C' = scale * C + offset
    applied to every breakpoint and deflection state of the element's table
    (the flat-plate model beyond the table is not changed); incidence_deg:
    added to the element's incidence [deg]; shared: one draw for the whole
    group (e.g. a wing-wide C_L error) instead of one per element. An element
    in several groups gets all of their draws, composed in order
    (``jaxflight.core.dispersion.sample_dispersion``).
    """

    elements: tuple = ("all",)
    cl_scale: Dist = C(1.0)
    cl_offset: Dist = C(0.0)
    cd_scale: Dist = C(1.0)
    cd_offset: Dist = C(0.0)
    incidence_deg: Dist = C(0.0)
    shared: bool = False


@dataclass(frozen=True)
class Dispersions:
    """Aircraft parameter dispersions.

    mass_scale: multiplies the total mass; inertia_scale: multiplies the
    inertia tensor (on top of mass_scale); cg_shift_x/y/z: moves the centre of
    gravity (the whole mass distribution) along body x fwd / y port / z up [m];
    thrust_scale: multiplies max thrust; elements: ``ElementDispersion`` groups.
    """

    mass_scale: Dist = C(1.0)
    inertia_scale: Dist = C(1.0)
    cg_shift_x: Dist = C(0.0)
    cg_shift_y: Dist = C(0.0)
    cg_shift_z: Dist = C(0.0)
    thrust_scale: Dist = C(1.0)
    elements: tuple = ()


@dataclass(frozen=True)
class ControlSpec:
    """How the aircraft is controlled.

    mode: "constant" (``constant``: (name, Dist) pairs, per-lane draws allowed),
    "schedule" (piecewise-linear in time through ``schedule_time`` [s] with
    ``schedule``: (name, values) pairs; held beyond the ends) or "autopilot"
    (``jaxflight.control.autopilot``; ``gains``: (name, value) pairs overriding
    ``AutopilotGains`` defaults, angles in deg; the trim feed-forward
    ``trim_throttle``, ``trim_elevator``, ``trim_pitch`` default to the
    aircraft's level trim at the mean airspeed target and initial altitude;
    targets "initial" = the lane's own initial value, or a distribution).
    Constant controls may be "trim" (the level trim at the mean initial
    airspeed and altitude). ``control_rate`` [Hz]: the autopilot's update rate, None (the
    default) for every physics step; a lower rate runs the autopilot every
    ``control_every(dt)`` physics steps, its controls held in between (zero-order hold,
    ``jaxflight.control.hold``) and its integrators advanced by its own period. The period
    ``1 / control_rate`` must be a whole number of physics steps (checked on reading).
    """

    mode: str = "autopilot"
    constant: tuple = (("throttle", Dist.trim()), ("elevator", Dist.trim()))
    schedule_time: tuple = ()
    schedule: tuple = ()
    gains: tuple = ()
    altitude_target: Any = "initial"
    airspeed_target: Any = C(55.0)
    heading_target: Any = "initial"
    control_rate: float | None = None

    def control_every(self, dt: float) -> int:
        """Physics steps per autopilot update (1 without ``control_rate``); see ``steps_per_update``."""
        return 1 if self.control_rate is None else steps_per_update(self.control_rate, dt)

    def gains_object(self, trim=None) -> AutopilotGains:
        """The autopilot's gains; ``trim``: a ``LevelTrim`` for the feed-forward the scenario leaves unset."""
        values = {}
        if trim is not None:
            values.update(trim_throttle=trim.throttle, trim_elevator=trim.elevator, trim_pitch=trim.pitch)
        for name, value in self.gains:
            values[name] = math.radians(value) if name in ANGLE_FIELDS else value
        return AutopilotGains(**values)


@dataclass(frozen=True)
class Wind:
    """Steady wind: horizontal speed [m/s], the heading it blows from [deg], vertical air speed [m/s]."""

    speed: Dist = C(0.0)
    from_heading_deg: Dist = C(0.0)
    vertical: Dist = C(0.0)


@dataclass(frozen=True)
class Gust:
    """A 1-cosine discrete gust (MIL-F-8785C 3.7.3): amplitude [m/s], start [s], duration [s], world direction."""

    enabled: bool = False
    amplitude: Dist = C(5.0)
    start: Dist = C(10.0)
    duration: Dist = C(4.0)
    direction: tuple = (0.0, 0.0, 1.0)


@dataclass(frozen=True)
class Turbulence:
    """Dryden turbulence (MIL-F-8785C): model "none" or "dryden", severity, intensity_scale (per-lane).

    coefficient_rate [Hz]: how often the Dryden filter coefficients (intensities and scale
    lengths against the height, correlation times against the airspeed) are recomputed; None
    (the default) for every physics step. A lower rate holds them over ``coefficient_every(dt)``
    physics steps (the filter states still advance every step with fresh noise;
    ``jaxflight.environment.wind.WindField.coefficient_every``); its accuracy against every step
    is measured in docs/performance.md. The period must be a whole number of physics steps.
    """

    model: str = "none"
    severity: str = "light"
    intensity_scale: Dist = C(1.0)
    coefficient_rate: float | None = None

    def coefficient_every(self, dt: float) -> int:
        """Physics steps per Dryden coefficient update (1 without ``coefficient_rate``)."""
        return 1 if self.coefficient_rate is None else steps_per_update(self.coefficient_rate, dt)


@dataclass(frozen=True)
class Environment:
    """ISA with a temperature offset [K]; ground altitude [m]; wind, gust and turbulence."""

    temperature_offset: Dist = C(0.0)
    ground_altitude: float = 0.0
    wind: Wind = Wind()
    gust: Gust = Gust()
    turbulence: Turbulence = Turbulence()


@dataclass(frozen=True)
class EventSpec:
    """Whether an event is watched and what it does to the lane ("stop": freeze it, "flag": only count)."""

    enabled: bool = True
    action: str = "flag"


@dataclass(frozen=True)
class Events:
    """Per-lane events, checked every step on the state at the start of the step.

    ground: altitude below ``environment.ground_altitude``; stall: a main-wing
    element beyond its critical angle; load_factor: body-z load factor
    n_z = F_z / (m g) outside [load_factor_min, load_factor_max]; nonfinite:
    the state went NaN/inf (always stops the lane, checked once per record).
    """

    ground: EventSpec = EventSpec(True, "stop")
    stall: EventSpec = EventSpec(True, "flag")
    load_factor: EventSpec = EventSpec(True, "flag")
    nonfinite: EventSpec = EventSpec(True, "stop")
    load_factor_min: float = -1.5
    load_factor_max: float = 3.8


@dataclass(frozen=True)
class Outputs:
    """Gathered outputs: names (see ``OUTPUTS``), histogram ranges ((name, (lo, hi)) pairs; defaults
    from ``OUTPUTS``), bins, reported quantiles, and how many lanes' trajectories are sampled."""

    names: tuple = ("altitude", "altitude_error", "airspeed", "roll_deg", "pitch_deg", "load_factor")
    ranges: tuple = ()
    bins: int = 256
    quantiles: tuple = (0.05, 0.5, 0.95)
    sample_lanes: int = 16

    def range_of(self, name: str) -> tuple:
        return dict(self.ranges).get(name, OUTPUTS[name][1])


@dataclass(frozen=True)
class Scenario:
    """A complete Monte Carlo scenario (see the module doc; every field has a default).

    aircraft: "bourg" (the seed's plane), "bourg_seed", another shipped aircraft
    ("c172") or a path to an aircraft TOML file (relative paths resolve against ``base_dir``).
    """

    name: str = "scenario"
    description: str = ""
    aircraft: str = "bourg"
    base_dir: str = ""
    simulation: Simulation = Simulation()
    initial: InitialConditions = InitialConditions()
    dispersions: Dispersions = Dispersions()
    controls: ControlSpec = ControlSpec()
    environment: Environment = Environment()
    events: Events = Events()
    outputs: Outputs = Outputs()

    def replace(self, **changes) -> Scenario:
        return dataclasses.replace(self, **changes)

    def load_aircraft(self, source: str = "<scenario>"):
        """The nominal ``Aircraft`` (SI). Raises ``ScenarioError`` (field 'aircraft') if it cannot be loaded."""
        from jaxflight.io.aircraft_file import SHIPPED, bourg, load_aircraft

        if self.aircraft == "bourg":
            return bourg()
        if self.aircraft == "bourg_seed":
            return bourg("seed")
        path = Path(self.aircraft)
        if self.aircraft in SHIPPED and not (Path(self.base_dir) / path).exists():
            return load_aircraft(self.aircraft)  # a shipped aircraft by name ("c172")
        if not path.is_absolute() and self.base_dir:
            path = Path(self.base_dir) / path
        try:
            return load_aircraft(path)
        except FileNotFoundError:
            raise ScenarioError(source, "aircraft", f"no aircraft file {str(path)!r}; give \"bourg\" or a path "
                                "to an aircraft TOML file") from None
        except AircraftFileError as err:
            raise ScenarioError(source, "aircraft", f"the aircraft file is invalid: {err}") from None

    def to_dict(self) -> dict:
        """The scenario as a TOML-shaped dict (``scenario_from_dict`` reads it back)."""
        from jaxflight.montecarlo.scenario.toml_writer import scenario_to_dict

        return scenario_to_dict(self)

    def to_toml(self) -> str:
        """The scenario as TOML text (``scenario_from_toml`` reads it back)."""
        from jaxflight.montecarlo.scenario.toml_writer import emit_toml

        return emit_toml(self.to_dict())

    def fingerprint(self) -> str:
        """A SHA-256 of the scenario's canonical JSON (checkpoints refuse a different scenario)."""
        blob = json.dumps(self.to_dict(), sort_keys=True, default=str).encode()
        return hashlib.sha256(blob).hexdigest()

    def validate(self, source: str = "<scenario>") -> Scenario:
        """Check a dataclass-built scenario the same way files are checked; returns it."""
        from jaxflight.montecarlo.scenario.toml_reader import scenario_from_dict

        return scenario_from_dict(self.to_dict(), source=source, base_dir=self.base_dir)


def resolve_trim(scenario: Scenario, aircraft):
    """(scenario with every "trim" replaced by numbers, the ``LevelTrim`` used or None).

    The trim is the aircraft's level trim (``jaxflight.analysis.trim_cache.level_trim``)
    at the mean initial airspeed and altitude (constant controls, initial pitch)
    or, under the autopilot, at the mean airspeed target (feed-forward).
    """
    from jaxflight.analysis.trim_cache import level_trim

    ic, c = scenario.initial, scenario.controls
    uses_trim = ic.pitch_deg.from_trim or c.mode == "autopilot" or any(d.from_trim for _, d in c.constant)
    if not uses_trim:
        return scenario, None
    airspeed = ic.airspeed.mean
    if c.mode == "autopilot" and isinstance(c.airspeed_target, Dist):
        airspeed = c.airspeed_target.mean
    try:
        point = level_trim(aircraft, airspeed, ic.altitude.mean)
    except ValueError as err:
        raise ScenarioError("<scenario>", "initial", f"the scenario asks for a trim: {err}") from None
    initial = dataclasses.replace(ic, pitch_deg=ic.pitch_deg.at_trim(math.degrees(point.pitch)))
    values = {"throttle": point.throttle, "elevator": point.elevator}
    constant = tuple((n, d.at_trim(values[n]) if d.from_trim else d) for n, d in c.constant)
    controls = dataclasses.replace(c, constant=constant)
    return dataclasses.replace(scenario, initial=initial, controls=controls), point


__all__ = ["CONTROL_NAMES", "DATA_DIR", "DEFAULT_SCENARIO_PATH", "EVENT_ACTIONS", "EVENT_NAMES", "OUTPUTS",
           "TRIM_CONTROLS", "ControlSpec", "Dispersions", "Dist", "ElementDispersion", "Environment", "EventSpec",
           "Events", "Gust", "InitialConditions", "Outputs", "Scenario", "ScenarioError", "Simulation", "Turbulence",
           "Wind", "resolve_trim", "steps_per_update"]
