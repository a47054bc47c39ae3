"""Monte Carlo scenarios, the TOML reader: ``scenario_from_dict``, ``scenario_from_toml``, ``load_scenario``.

Files are untrusted input: parsed with ``tomllib`` and checked field by field
on the host (``jaxflight.io.fields.FieldChecker``); every problem raises a
``ScenarioError`` naming the file and the field. One reader per TOML table.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

import numpy as np

from jaxflight.control.autopilot import GAIN_FIELDS
from jaxflight.core.integrators import INTEGRATORS
from jaxflight.environment.wind import SEVERITIES
from jaxflight.io.fields import FieldChecker
from jaxflight.montecarlo.scenario.schema import (
    CONTROL_NAMES,
    DEFAULT_SCENARIO_PATH,
    EVENT_ACTIONS,
    EVENT_NAMES,
    OUTPUTS,
    TRIM_CONTROLS,
    C,
    ControlSpec,
    Dispersions,
    Dist,
    ElementDispersion,
    Environment,
    Events,
    EventSpec,
    Gust,
    InitialConditions,
    Outputs,
    Scenario,
    ScenarioError,
    Simulation,
    Turbulence,
    Wind,
    steps_per_update,
)


def _dist(chk: FieldChecker, parent: dict, key: str, where: str, default: Dist, *,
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


def _rate(chk, parent: dict, key: str, where: str, default):
    """An optional update rate [Hz] (> 0; None when absent); its period is checked against dt by ``_check_rates``."""
    if key not in parent:
        return default
    return chk.number(parent, key, where, positive=True)


def _check_rates(chk, scn: Scenario) -> None:
    """Update rates whose period is not a whole number of physics steps (or is shorter than one) are refused."""
    dt = scn.simulation.dt
    rates = (("controls.autopilot.control_rate", scn.controls.control_rate),
             ("environment.turbulence.coefficient_rate", scn.environment.turbulence.coefficient_rate))
    uses = {"controls.autopilot.control_rate": (scn.controls.mode == "autopilot", "controls.mode = \"autopilot\""),
            "environment.turbulence.coefficient_rate": (scn.environment.turbulence.model == "dryden",
                                                        "environment.turbulence.model = \"dryden\"")}
    for field, rate in rates:
        if rate is not None and not uses[field][0]:
            chk.fail(field, f"applies only with {uses[field][1]}; remove it")
        if rate is not None:
            try:
                steps_per_update(rate, dt)
            except ValueError as err:
                chk.fail(field, str(err))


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

    sim = _read_simulation(chk, data, d0)
    initial = _read_initial(chk, data, d0)
    dispersions = _read_dispersions(chk, data, d0)
    controls = _read_controls(chk, data, d0)
    environment = _read_environment(chk, data, d0)
    events = _read_events(chk, data, d0)
    outputs = _read_outputs(chk, data, d0)

    scn = Scenario(name=name, description=description, aircraft=aircraft, base_dir=str(base_dir),
                   simulation=sim, initial=initial, dispersions=dispersions, controls=controls,
                   environment=environment, events=events, outputs=outputs)
    _check_rates(chk, scn)
    _check_aircraft(chk, scn)
    return scn


def _read_simulation(chk: FieldChecker, data: dict, d0: Scenario):
    """The [simulation] table, defaults from ``d0``."""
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
    return sim



def _read_initial(chk: FieldChecker, data: dict, d0: Scenario):
    """The [initial] table, defaults from ``d0``."""
    fields_ic = [f.name for f in dataclasses.fields(InitialConditions)]
    s = _section(chk, data, "initial", set(fields_ic))
    ic = {}
    for f in fields_ic:
        ic[f] = _dist(chk, s, f, "initial.", getattr(d0.initial, f), positive=(f == "airspeed"),
                      trim_allowed=(f == "pitch_deg"))
    initial = InitialConditions(**ic)
    return initial



def _read_dispersions(chk: FieldChecker, data: dict, d0: Scenario):
    """The [dispersions] table, defaults from ``d0``."""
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
    return dispersions



def _read_controls(chk: FieldChecker, data: dict, d0: Scenario):
    """The [controls] table, defaults from ``d0``."""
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
    ap = _section(chk, s, "autopilot", set(GAIN_FIELDS) | {"altitude_target", "airspeed_target", "heading_target",
                                                           "control_rate"}, w)
    gains = []
    for g in GAIN_FIELDS:
        if g in ap:
            gains.append((g, chk.number(ap, g, f"{w}autopilot.")))
    controls = ControlSpec(
        mode=mode, constant=constant, schedule_time=schedule_time, schedule=schedule, gains=tuple(gains),
        altitude_target=_target(chk, ap, "altitude_target", f"{w}autopilot.", d0.controls.altitude_target),
        airspeed_target=_target(chk, ap, "airspeed_target", f"{w}autopilot.", d0.controls.airspeed_target),
        heading_target=_target(chk, ap, "heading_target", f"{w}autopilot.", d0.controls.heading_target),
        control_rate=_rate(chk, ap, "control_rate", f"{w}autopilot.", d0.controls.control_rate),
    )
    return controls



def _read_environment(chk: FieldChecker, data: dict, d0: Scenario):
    """The [environment] table, defaults from ``d0``."""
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
    ts = _section(chk, s, "turbulence", {"model", "severity", "intensity_scale", "coefficient_rate"}, w)
    turb = Turbulence(model=chk.string(ts, "model", f"{w}turbulence.", "dryden" if ts else "none"),
                      severity=chk.string(ts, "severity", f"{w}turbulence.", "light"),
                      intensity_scale=_dist(chk, ts, "intensity_scale", f"{w}turbulence.", C(1.0), nonnegative=True),
                      coefficient_rate=_rate(chk, ts, "coefficient_rate", f"{w}turbulence.",
                                             d0.environment.turbulence.coefficient_rate))
    if turb.model not in ("none", "dryden"):
        chk.fail(f"{w}turbulence.model", f"unknown model {turb.model!r}; use \"dryden\" or \"none\"")
    if turb.severity not in SEVERITIES:
        chk.fail(f"{w}turbulence.severity", f"unknown severity {turb.severity!r}; use one of {', '.join(SEVERITIES)}")
    environment = Environment(temperature_offset=_dist(chk, s, "temperature_offset", w, C(0.0)),
                              ground_altitude=chk.number(s, "ground_altitude", w, 0.0),
                              wind=wind, gust=gust, turbulence=turb)
    return environment



def _read_events(chk: FieldChecker, data: dict, d0: Scenario):
    """The [events] table, defaults from ``d0``."""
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
    return events



def _read_outputs(chk: FieldChecker, data: dict, d0: Scenario):
    """The [outputs] table, defaults from ``d0``."""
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
    return outputs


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


def default_scenario() -> Scenario:
    """The shipped default: the seed's plane in light Dryden turbulence and wind, dispersed, under the autopilot."""
    return load_scenario(DEFAULT_SCENARIO_PATH)


__all__ = ["default_scenario", "load_scenario", "scenario_from_dict", "scenario_from_toml"]
