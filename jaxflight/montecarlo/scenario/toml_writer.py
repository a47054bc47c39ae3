"""Monte Carlo scenarios, the TOML writer: ``scenario_to_dict`` and ``emit_toml`` (``Scenario.to_toml``).

The dict has the shape the reader takes (``toml_reader.scenario_from_dict`` reads it back).
"""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

from jaxflight.montecarlo.scenario.schema import EVENT_NAMES, Dist, Scenario


def _dv(d: Dist):
    return d.to_toml_value()


def scenario_to_dict(s: Scenario) -> dict:
    """The scenario as a TOML-shaped dict."""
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
    if c.control_rate is not None:  # written only when set: older scenarios keep their fingerprints
        ap["control_rate"] = c.control_rate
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
    if e.turbulence.coefficient_rate is not None:  # only when set, as control_rate
        out["environment"]["turbulence"]["coefficient_rate"] = e.turbulence.coefficient_rate
    ev = {n: {"enabled": getattr(s.events, n).enabled, "action": getattr(s.events, n).action} for n in EVENT_NAMES}
    ev["load_factor"].update(min=s.events.load_factor_min, max=s.events.load_factor_max)
    out["events"] = ev
    o = s.outputs
    out["outputs"] = {"names": list(o.names), "ranges": {n: list(r) for n, r in o.ranges}, "bins": o.bins,
                      "quantiles": list(o.quantiles), "sample_lanes": o.sample_lanes}
    return out


def toml_value(v) -> str:
    """One TOML value (bool, number, inf, string, array, inline table)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        if isinstance(v, float) and math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def emit_toml(d: dict, prefix: str = "") -> str:
    """Inline values first, then sub-tables ([a.b]) and arrays of tables ([[a.b]])."""
    is_table = lambda v: isinstance(v, dict) and "dist" not in v and bool(v)
    is_table_array = lambda v: isinstance(v, list) and bool(v) and all(is_table(x) for x in v)
    lines = [f"{k} = {toml_value(v)}" for k, v in d.items() if not (is_table(v) or is_table_array(v))]
    text = "\n".join(lines) + ("\n" if lines else "")
    for k, v in d.items():
        name = f"{prefix}{k}"
        if is_table(v):
            text += f"\n[{name}]\n" + emit_toml(v, f"{name}.")
        elif is_table_array(v):
            for item in v:
                text += f"\n[[{name}]]\n" + emit_toml(item, f"{name}.")
    return text


__all__ = ["emit_toml", "scenario_to_dict", "toml_value"]
