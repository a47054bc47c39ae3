"""Monte Carlo scenarios: a dataclass, and the same thing as a TOML file.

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
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from jaxflight.core import status
from jaxflight.control.autopilot import ANGLE_FIELDS, GAIN_FIELDS, AutopilotGains
from jaxflight.core.integrators import INTEGRATORS
from jaxflight.io.aircraft_file import AircraftFileError
from jaxflight.io.fields import FieldChecker, FieldError
from jaxflight.environment.wind import SEVERITIES

DATA_DIR = Path(__file__).resolve().parent.parent / "data"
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
    group (e.g. a wing-wide C_L error) instead of one per element.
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
    airspeed and altitude).
    """

    mode: str = "autopilot"
    constant: tuple = (("throttle", Dist.trim()), ("elevator", Dist.trim()))
    schedule_time: tuple = ()
    schedule: tuple = ()
    gains: tuple = ()
    altitude_target: Any = "initial"
    airspeed_target: Any = C(55.0)
    heading_target: Any = "initial"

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
    """Dryden turbulence (MIL-F-8785C): model "none" or "dryden", severity, intensity_scale (per-lane)."""

    model: str = "none"
    severity: str = "light"
    intensity_scale: Dist = C(1.0)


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
        return _to_dict(self)

    def to_toml(self) -> str:
        """The scenario as TOML text (``scenario_from_toml`` reads it back)."""
        return _emit_toml(self.to_dict())

    def fingerprint(self) -> str:
        """A SHA-256 of the scenario's canonical JSON (checkpoints refuse a different scenario)."""
        blob = json.dumps(self.to_dict(), sort_keys=True, default=str).encode()
        return hashlib.sha256(blob).hexdigest()

    def validate(self, source: str = "<scenario>") -> Scenario:
        """Check a dataclass-built scenario the same way files are checked; returns it."""
        return scenario_from_dict(self.to_dict(), source=source, base_dir=self.base_dir)


# ----------------------------------------------------------------------------------------------
# parsing


def _dist(chk: _ScenarioChecker, parent: dict, key: str, where: str, default: Dist, *,
          nonnegative: bool = False, positive: bool = False, trim_allowed: bool = False) -> Dist:
    full = f"{where}{key}"
    if key not in parent:
        return default
    value = parent[key]
    if trim_allowed and value == "trim":
        return Dist.trim()
    if trim_allowed and isinstance(value, dict) and value.get("mean") == "trim":
        chk.known(value, {"dist", "mean", "std"}, f"{full}.")
        if value.get("dist") != "normal":
            chk.fail(f"{full}.dist", "a \"trim\" mean needs dist = \"normal\"")
        return Dist.trim(chk.number(value, "std", f"{full}.", nonnegative=True))
    if isinstance(value, bool) or not isinstance(value, (int, float, dict)):
        chk.fail(full, "must be a number or a distribution table { dist = \"normal\", mean = .., std = .. }"
                 + (" or \"trim\"" if trim_allowed else "") + f", got {type(value).__name__} {value!r}")
    if not isinstance(value, dict):
        v = chk.number(parent, key, where)
        if positive and v <= 0:
            chk.fail(full, f"must be > 0, got {v}")
        if nonnegative and v < 0:
            chk.fail(full, f"must be >= 0, got {v}")
        return Dist.constant(v)
    kind = chk.string(value, "dist", f"{full}.", default="") or None
    if kind is None:
        chk.fail(f"{full}.dist", "missing; use \"normal\", \"uniform\" or \"constant\"")
    sub = f"{full}."
    if kind == "constant":
        chk.known(value, {"dist", "value"}, sub)
        v = chk.number(value, "value", sub)
        d = Dist.constant(v)
        lo = hi = v
    elif kind == "normal":
        chk.known(value, {"dist", "mean", "std", "low", "high"}, sub)
        mean = chk.number(value, "mean", sub)
        std = chk.number(value, "std", sub, nonnegative=True)
        lo = chk.number(value, "low", sub, -math.inf) if "low" in value else -math.inf
        hi = chk.number(value, "high", sub, math.inf) if "high" in value else math.inf
        if not lo < hi:
            chk.fail(f"{sub}high", f"must be > low ({lo}), got {hi}")
        if not lo <= mean <= hi:
            chk.fail(f"{sub}mean", f"must lie in [low, high] = [{lo}, {hi}], got {mean}")
        d = Dist.normal(mean, std, lo, hi)
    elif kind == "uniform":
        chk.known(value, {"dist", "low", "high"}, sub)
        lo = chk.number(value, "low", sub)
        hi = chk.number(value, "high", sub)
        if hi < lo:
            chk.fail(f"{sub}high", f"must be >= low ({lo}), got {hi}")
        d = Dist.uniform(lo, hi)
    else:
        chk.fail(f"{sub}dist", f"unknown distribution {kind!r}; use \"normal\", \"uniform\" or \"constant\"")
    if positive and lo <= 0:
        chk.fail(full, "must be > 0 for every draw: give a distribution bounded above 0 (e.g. low = ...)")
    if nonnegative and lo < 0:
        chk.fail(full, "must be >= 0 for every draw: give a distribution bounded at 0 or above (e.g. low = 0)")
    return d


def _section(chk, parent: dict, key: str, allowed: set, where: str = "") -> dict:
    sec = chk.table(parent, key, where, required=False)
    chk.known(sec, allowed, f"{where}{key}.")
    return sec


def _target(chk, parent: dict, key: str, where: str, default):
    if key not in parent:
        return default
    value = parent[key]
    if value == "initial":
        return "initial"
    if isinstance(value, str):
        chk.fail(f"{where}{key}", f"must be \"initial\" or a number / distribution, got {value!r}")
    return _dist(chk, parent, key, where, C(0.0))


def scenario_from_dict(data: dict, source: str = "<dict>", base_dir: str | Path = "") -> Scenario:
    """Build a ``Scenario`` from a parsed TOML document (see ``default_scenario.toml``).

    Raises:
      ScenarioError: naming ``source`` and the offending field.
    """
    chk = FieldChecker(source, ScenarioError)
    if not isinstance(data, dict):
        chk.fail("<file>", "must be a TOML table")
    top = {"name", "description", "aircraft", "simulation", "initial", "dispersions", "controls", "environment",
           "events", "outputs"}
    chk.known(data, top, "")
    d0 = Scenario()
    name = chk.string(data, "name", "", default=d0.name)
    description = chk.string(data, "description", "", default="")
    aircraft = chk.string(data, "aircraft", "", default="bourg")
    if not aircraft:
        chk.fail("aircraft", "must not be empty; give \"bourg\" or a path to an aircraft TOML file")

    # simulation
    s = _section(chk, data, "simulation", {"duration", "dt", "integrator", "record_interval"})
    w = "simulation."
    sim = Simulation(
        duration=chk.number(s, "duration", w, d0.simulation.duration, positive=True),
        dt=chk.number(s, "dt", w, d0.simulation.dt, positive=True),
        integrator=chk.string(s, "integrator", w, d0.simulation.integrator),
        record_interval=chk.number(s, "record_interval", w, d0.simulation.record_interval, positive=True),
    )
    if sim.integrator not in INTEGRATORS:
        chk.fail(f"{w}integrator", f"unknown integrator {sim.integrator!r}; use one of {', '.join(INTEGRATORS)}")
    if sim.dt > 0.1:
        chk.fail(f"{w}dt", f"{sim.dt} s is too coarse for the flight model; use dt <= 0.1 s (0.01 is typical)")
    ratio = sim.record_interval / sim.dt
    if abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio) or round(ratio) < 1:
        chk.fail(f"{w}record_interval", f"must be a whole multiple of dt = {sim.dt}, got {sim.record_interval}")
    ratio = sim.duration / sim.record_interval
    if abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio) or round(ratio) < 1:
        chk.fail(f"{w}duration", f"must be a whole multiple of record_interval = {sim.record_interval}, "
                 f"got {sim.duration}")

    # initial conditions
    fields_ic = [f.name for f in dataclasses.fields(InitialConditions)]
    s = _section(chk, data, "initial", set(fields_ic))
    ic = {}
    for f in fields_ic:
        ic[f] = _dist(chk, s, f, "initial.", getattr(d0.initial, f), positive=(f == "airspeed"), trim_allowed=(f == "pitch_deg"))
    initial = InitialConditions(**ic)

    # dispersions
    disp_scalar = ["mass_scale", "inertia_scale", "cg_shift_x", "cg_shift_y", "cg_shift_z", "thrust_scale"]
    s = _section(chk, data, "dispersions", set(disp_scalar) | {"elements"})
    dv = {}
    for f in disp_scalar:
        dv[f] = _dist(chk, s, f, "dispersions.", getattr(d0.dispersions, f),
                      positive=f in ("mass_scale", "inertia_scale"), nonnegative=(f == "thrust_scale"))
    groups = []
    raw_groups = s.get("elements", [])
    if not isinstance(raw_groups, list) or not all(isinstance(g, dict) for g in raw_groups):
        chk.fail("dispersions.elements", "must be an array of tables ([[dispersions.elements]] ...)")
    ed_fields = {"elements", "cl_scale", "cl_offset", "cd_scale", "cd_offset", "incidence_deg", "shared"}
    for i, g in enumerate(raw_groups):
        w = f"dispersions.elements[{i}]."
        chk.known(g, ed_fields, w)
        names = g.get("elements", "all")
        if isinstance(names, str):
            names = [names]
        if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
            chk.fail(f"{w}elements", f"must be \"all\" or a non-empty list of element names, got {names!r}")
        de = ElementDispersion()
        groups.append(ElementDispersion(
            elements=tuple(names),
            cl_scale=_dist(chk, g, "cl_scale", w, de.cl_scale),
            cl_offset=_dist(chk, g, "cl_offset", w, de.cl_offset),
            cd_scale=_dist(chk, g, "cd_scale", w, de.cd_scale),
            cd_offset=_dist(chk, g, "cd_offset", w, de.cd_offset),
            incidence_deg=_dist(chk, g, "incidence_deg", w, de.incidence_deg),
            shared=chk.boolean(g, "shared", w, False),
        ))
    dispersions = Dispersions(**dv, elements=tuple(groups))

    # controls
    s = _section(chk, data, "controls", {"mode", "constant", "schedule", "autopilot"})
    w = "controls."
    mode = chk.string(s, "mode", w, d0.controls.mode)
    if mode not in ("constant", "schedule", "autopilot"):
        chk.fail(f"{w}mode", f"unknown mode {mode!r}; use \"constant\", \"schedule\" or \"autopilot\"")
    const = _section(chk, s, "constant", set(CONTROL_NAMES), w)
    if "constant" in s:
        constant = tuple((n, _dist(chk, const, n, f"{w}constant.", C(0.0), trim_allowed=n in TRIM_CONTROLS))
                         for n in CONTROL_NAMES if n in const)
    else:
        constant = d0.controls.constant
    sched = _section(chk, s, "schedule", set(CONTROL_NAMES) | {"time"}, w)
    schedule_time, schedule = (), ()
    if sched:
        t = chk.vector(sched, "time", f"{w}schedule.")
        if len(t) < 1 or np.any(np.diff(t) <= 0):
            chk.fail(f"{w}schedule.time", "must be a strictly increasing list of times [s]")
        schedule_time = tuple(float(x) for x in t)
        rows = []
        for n in CONTROL_NAMES:
            if n in sched:
                v = chk.vector(sched, n, f"{w}schedule.", length=len(t))
                rows.append((n, tuple(float(x) for x in v)))
        if not rows:
            chk.fail(f"{w}schedule", f"give at least one control list ({', '.join(CONTROL_NAMES)})")
        schedule = tuple(rows)
    if mode == "schedule" and not sched:
        chk.fail(f"{w}schedule", "mode = \"schedule\" needs a [controls.schedule] table with time = [...]")
    ap = _section(chk, s, "autopilot", set(GAIN_FIELDS) | {"altitude_target", "airspeed_target", "heading_target"}, w)
    gains = []
    for g in GAIN_FIELDS:
        if g in ap:
            gains.append((g, chk.number(ap, g, f"{w}autopilot.")))
    controls = ControlSpec(
        mode=mode, constant=constant, schedule_time=schedule_time, schedule=schedule, gains=tuple(gains),
        altitude_target=_target(chk, ap, "altitude_target", f"{w}autopilot.", d0.controls.altitude_target),
        airspeed_target=_target(chk, ap, "airspeed_target", f"{w}autopilot.", d0.controls.airspeed_target),
        heading_target=_target(chk, ap, "heading_target", f"{w}autopilot.", d0.controls.heading_target),
    )

    # environment
    s = _section(chk, data, "environment", {"temperature_offset", "ground_altitude", "wind", "gust", "turbulence"})
    w = "environment."
    ws = _section(chk, s, "wind", {"speed", "from_heading_deg", "vertical"}, w)
    wind = Wind(speed=_dist(chk, ws, "speed", f"{w}wind.", C(0.0), nonnegative=True),
                from_heading_deg=_dist(chk, ws, "from_heading_deg", f"{w}wind.", C(0.0)),
                vertical=_dist(chk, ws, "vertical", f"{w}wind.", C(0.0)))
    gs = _section(chk, s, "gust", {"enabled", "amplitude", "start", "duration", "direction"}, w)
    dg = Gust()
    direction = tuple(float(x) for x in chk.vector(gs, "direction", f"{w}gust.", 3, default=list(dg.direction)))
    norm = math.sqrt(sum(x * x for x in direction))
    if norm == 0:
        chk.fail(f"{w}gust.direction", "must not be the zero vector (world frame, z up)")
    gust = Gust(enabled=chk.boolean(gs, "enabled", f"{w}gust.", bool(gs)),
                amplitude=_dist(chk, gs, "amplitude", f"{w}gust.", dg.amplitude),
                start=_dist(chk, gs, "start", f"{w}gust.", dg.start),
                duration=_dist(chk, gs, "duration", f"{w}gust.", dg.duration, positive=True),
                direction=tuple(x / norm for x in direction))
    ts = _section(chk, s, "turbulence", {"model", "severity", "intensity_scale"}, w)
    turb = Turbulence(model=chk.string(ts, "model", f"{w}turbulence.", "dryden" if ts else "none"),
                      severity=chk.string(ts, "severity", f"{w}turbulence.", "light"),
                      intensity_scale=_dist(chk, ts, "intensity_scale", f"{w}turbulence.", C(1.0), nonnegative=True))
    if turb.model not in ("none", "dryden"):
        chk.fail(f"{w}turbulence.model", f"unknown model {turb.model!r}; use \"dryden\" or \"none\"")
    if turb.severity not in SEVERITIES:
        chk.fail(f"{w}turbulence.severity", f"unknown severity {turb.severity!r}; use one of {', '.join(SEVERITIES)}")
    environment = Environment(temperature_offset=_dist(chk, s, "temperature_offset", w, C(0.0)),
                              ground_altitude=chk.number(s, "ground_altitude", w, 0.0),
                              wind=wind, gust=gust, turbulence=turb)

    # events
    s = _section(chk, data, "events", set(EVENT_NAMES))
    ev = {}
    de = Events()
    lf = (de.load_factor_min, de.load_factor_max)
    for ev_name in EVENT_NAMES:
        spec = getattr(de, ev_name)
        allowed = {"enabled", "action"} | ({"min", "max"} if ev_name == "load_factor" else set())
        sec = _section(chk, s, ev_name, allowed, "events.")
        w = f"events.{ev_name}."
        action = chk.string(sec, "action", w, spec.action)
        if action not in EVENT_ACTIONS:
            chk.fail(f"{w}action", f"unknown action {action!r}; use \"stop\" or \"flag\"")
        enabled = chk.boolean(sec, "enabled", w, spec.enabled)
        if ev_name == "nonfinite" and (action != "stop" or not enabled):
            chk.fail(f"{w}action", "a non-finite lane is always stopped (frozen at its last finite state)")
        ev[ev_name] = EventSpec(enabled, action)
        if ev_name == "load_factor":
            lf = (chk.number(sec, "min", w, lf[0]), chk.number(sec, "max", w, lf[1]))
            if not lf[0] < lf[1]:
                chk.fail(f"{w}max", f"must be > min ({lf[0]}), got {lf[1]}")
    events = Events(**ev, load_factor_min=lf[0], load_factor_max=lf[1])

    # outputs
    s = _section(chk, data, "outputs", {"names", "ranges", "bins", "quantiles", "sample_lanes"})
    w = "outputs."
    do = Outputs()
    names = s.get("names", list(do.names))
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        chk.fail(f"{w}names", f"must be a non-empty list of output names ({', '.join(OUTPUTS)})")
    for i, n in enumerate(names):
        if n not in OUTPUTS:
            chk.fail(f"{w}names[{i}]", f"unknown output {n!r}; use one of {', '.join(OUTPUTS)}")
    if len(set(names)) != len(names):
        chk.fail(f"{w}names", "lists an output twice")
    rs = _section(chk, s, "ranges", set(OUTPUTS), w)
    ranges = []
    for n in rs:
        lohi = chk.vector(rs, n, f"{w}ranges.", 2)
        if not lohi[0] < lohi[1]:
            chk.fail(f"{w}ranges.{n}", f"must be [low, high] with low < high, got {list(lohi)}")
        ranges.append((n, (float(lohi[0]), float(lohi[1]))))
    bins = chk.number(s, "bins", w, do.bins, positive=True)
    if bins != int(bins) or not 2 <= bins <= 4096:
        chk.fail(f"{w}bins", f"must be a whole number in [2, 4096], got {bins}")
    qs = tuple(float(q) for q in chk.vector(s, "quantiles", w, default=list(do.quantiles)))
    if not all(0.0 <= q <= 1.0 for q in qs):
        chk.fail(f"{w}quantiles", f"must lie in [0, 1], got {list(qs)}")
    sample = chk.number(s, "sample_lanes", w, do.sample_lanes, nonnegative=True)
    if sample != int(sample):
        chk.fail(f"{w}sample_lanes", f"must be a whole number, got {sample}")
    outputs = Outputs(names=tuple(names), ranges=tuple(ranges), bins=int(bins), quantiles=qs, sample_lanes=int(sample))

    scn = Scenario(name=name, description=description, aircraft=aircraft, base_dir=str(base_dir),
                   simulation=sim, initial=initial, dispersions=dispersions, controls=controls,
                   environment=environment, events=events, outputs=outputs)
    _check_aircraft(chk, scn)
    return scn


def _check_aircraft(chk, scn: Scenario) -> None:
    """The aircraft must load, and element names in the dispersions must exist in it."""
    aircraft = scn.load_aircraft(source=chk.source)
    names = set(aircraft.element_names)
    for i, g in enumerate(scn.dispersions.elements):
        for name in g.elements:
            if name != "all" and name not in names:
                chk.fail(f"dispersions.elements[{i}].elements", f"no element named {name!r} in aircraft "
                         f"{aircraft.name!r}; its elements: {', '.join(aircraft.element_names)} (or \"all\")")


def scenario_from_toml(text: str, source: str = "<string>", base_dir: str | Path = "") -> Scenario:
    """Parse a scenario from TOML text."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(source, "<file>", f"not valid TOML: {err}") from None
    return scenario_from_dict(data, source=source, base_dir=base_dir)


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate a scenario TOML file (relative aircraft paths resolve against its folder).

    Raises:
      ScenarioError: naming the file and the field; FileNotFoundError: no such file.
    """
    path = Path(path)
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ScenarioError(str(path), "<file>", f"not UTF-8 text: {err}") from None
    return scenario_from_toml(text, source=str(path), base_dir=str(path.resolve().parent))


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


def default_scenario() -> Scenario:
    """The shipped default: the seed's plane in light Dryden turbulence and wind, dispersed, under the autopilot."""
    return load_scenario(DEFAULT_SCENARIO_PATH)


# ----------------------------------------------------------------------------------------------
# writing


def _dv(d: Dist):
    return d.to_toml_value()


def _to_dict(s: Scenario) -> dict:
    out: dict[str, Any] = {"name": s.name}
    if s.description:
        out["description"] = s.description
    out["aircraft"] = s.aircraft
    out["simulation"] = dataclasses.asdict(s.simulation)
    out["initial"] = {f.name: _dv(getattr(s.initial, f.name)) for f in dataclasses.fields(s.initial)}
    disp = {f: _dv(getattr(s.dispersions, f)) for f in
            ("mass_scale", "inertia_scale", "cg_shift_x", "cg_shift_y", "cg_shift_z", "thrust_scale")}
    disp["elements"] = [{"elements": list(g.elements), "cl_scale": _dv(g.cl_scale), "cl_offset": _dv(g.cl_offset),
                         "cd_scale": _dv(g.cd_scale), "cd_offset": _dv(g.cd_offset),
                         "incidence_deg": _dv(g.incidence_deg), "shared": g.shared} for g in s.dispersions.elements]
    out["dispersions"] = disp
    c = s.controls
    ctl: dict[str, Any] = {"mode": c.mode, "constant": {n: _dv(d) for n, d in c.constant}}
    if c.schedule_time:
        ctl["schedule"] = {"time": list(c.schedule_time), **{n: list(v) for n, v in c.schedule}}
    ap: dict[str, Any] = {k: v for k, v in c.gains}
    for t in ("altitude_target", "airspeed_target", "heading_target"):
        v = getattr(c, t)
        ap[t] = v if isinstance(v, str) else _dv(v)
    ctl["autopilot"] = ap
    out["controls"] = ctl
    e = s.environment
    out["environment"] = {
        "temperature_offset": _dv(e.temperature_offset), "ground_altitude": e.ground_altitude,
        "wind": {"speed": _dv(e.wind.speed), "from_heading_deg": _dv(e.wind.from_heading_deg),
                 "vertical": _dv(e.wind.vertical)},
        "gust": {"enabled": e.gust.enabled, "amplitude": _dv(e.gust.amplitude), "start": _dv(e.gust.start),
                 "duration": _dv(e.gust.duration), "direction": list(e.gust.direction)},
        "turbulence": {"model": e.turbulence.model, "severity": e.turbulence.severity,
                       "intensity_scale": _dv(e.turbulence.intensity_scale)},
    }
    ev = {n: {"enabled": getattr(s.events, n).enabled, "action": getattr(s.events, n).action} for n in EVENT_NAMES}
    ev["load_factor"].update(min=s.events.load_factor_min, max=s.events.load_factor_max)
    out["events"] = ev
    o = s.outputs
    out["outputs"] = {"names": list(o.names), "ranges": {n: list(r) for n, r in o.ranges}, "bins": o.bins,
                      "quantiles": list(o.quantiles), "sample_lanes": o.sample_lanes}
    return out


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        if isinstance(v, float) and math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _emit_toml(d: dict, prefix: str = "") -> str:
    """Inline values first, then sub-tables ([a.b]) and arrays of tables ([[a.b]])."""
    is_table = lambda v: isinstance(v, dict) and "dist" not in v and bool(v)
    is_table_array = lambda v: isinstance(v, list) and bool(v) and all(is_table(x) for x in v)
    lines = [f"{k} = {_toml_value(v)}" for k, v in d.items() if not (is_table(v) or is_table_array(v))]
    text = "\n".join(lines) + ("\n" if lines else "")
    for k, v in d.items():
        name = f"{prefix}{k}"
        if is_table(v):
            text += f"\n[{name}]\n" + _emit_toml(v, f"{name}.")
        elif is_table_array(v):
            for item in v:
                text += f"\n[[{name}]]\n" + _emit_toml(item, f"{name}.")
    return text


__all__ = [
    "CONTROL_NAMES",
    "DEFAULT_SCENARIO_PATH",
    "EVENT_NAMES",
    "OUTPUTS",
    "ControlSpec",
    "Dispersions",
    "Dist",
    "ElementDispersion",
    "Environment",
    "EventSpec",
    "Events",
    "Gust",
    "InitialConditions",
    "Outputs",
    "Scenario",
    "ScenarioError",
    "Simulation",
    "Turbulence",
    "Wind",
    "default_scenario",
    "load_scenario",
    "scenario_from_dict",
    "scenario_from_toml",
]
