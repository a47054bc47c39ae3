"""The real-time flight behind ``jaxflight fly``: one aircraft, the jitted step, paced to the wall clock.

``FlightSimulator`` holds the state and the pilot's controls, advances the simulation by as many
fixed steps as the elapsed wall time (times the time scale) asks for, and reports the state and
the HUD quantities. It knows nothing of the web: ``jaxflight.viewer.server`` drives it and turns
page messages into calls after ``parse_message`` has checked them.

Reset goes to the trim point that ``jaxflight.trim`` solves for the chosen airspeed and altitude
(wings level, straight and level, calm air), never to typed-in numbers.
"""

from __future__ import annotations

import json
import math

import numpy as np

from ..export.kinematics import air_angles, euler

#: Control name -> allowed range (the library's: throttle [0, 1], surfaces [-1, 1]).
CONTROL_RANGES = {"throttle": (0.0, 1.0), "aileron": (-1.0, 1.0), "elevator": (-1.0, 1.0), "rudder": (-1.0, 1.0),
                  "flap": (-1.0, 1.0)}
#: Allowed time scales (simulated seconds per wall-clock second).
TIME_SCALE_RANGE = (1.0 / 16.0, 16.0)
#: Longest page message accepted [characters].
MAX_MESSAGE = 4096
#: Most wall-clock time one call of ``advance`` makes up for [s] (a stalled page or machine does not
#: make the aircraft jump).
MAX_CATCH_UP = 0.25
INTEGRATORS = ("semi_implicit", "rk4", "euler")


class MessageError(ValueError):
    """A page message that is not one of the accepted ones (the reply says why)."""


def _number(value, name: str, lo: float, hi: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MessageError(f"{name} must be a number, got {json.dumps(value)[:40]}")
    value = float(value)
    if not math.isfinite(value) or not lo <= value <= hi:
        raise MessageError(f"{name} must be a finite number in [{lo:g}, {hi:g}], got {value!r}")
    return value


def parse_message(text) -> tuple[str, dict]:
    """Check one message from the page; returns (type, fields) or raises ``MessageError``.

    Accepted (JSON objects, at most ``MAX_MESSAGE`` characters, no other keys):
      ``{"type": "controls", "throttle": t, "aileron": a, "elevator": e, "rudder": r, "flap": f}``
        (any non-empty subset of the five; ranges as ``CONTROL_RANGES``);
      ``{"type": "pause", "paused": true|false}``;
      ``{"type": "time_scale", "value": s}`` with s in ``TIME_SCALE_RANGE``;
      ``{"type": "reset"}`` (back to the trim point).
    """
    if not isinstance(text, str):
        raise MessageError("messages must be JSON text")
    if len(text) > MAX_MESSAGE:
        raise MessageError(f"message too long ({len(text)} characters, at most {MAX_MESSAGE})")
    try:
        msg = json.loads(text)
    except ValueError as err:
        raise MessageError(f"not JSON: {err}") from None
    if not isinstance(msg, dict):
        raise MessageError("a message must be a JSON object with a 'type'")
    kind = msg.get("type")
    rest = {k: v for k, v in msg.items() if k != "type"}
    if kind == "controls":
        unknown = set(rest) - set(CONTROL_RANGES)
        if unknown:
            raise MessageError(f"unknown control(s) {', '.join(sorted(map(str, unknown)))}; "
                               f"use {', '.join(CONTROL_RANGES)}")
        if not rest:
            raise MessageError("a controls message needs at least one of " + ", ".join(CONTROL_RANGES))
        return kind, {k: _number(v, k, *CONTROL_RANGES[k]) for k, v in rest.items()}
    if kind == "pause":
        if set(rest) != {"paused"} or not isinstance(rest["paused"], bool):
            raise MessageError('a pause message is {"type": "pause", "paused": true or false}')
        return kind, rest
    if kind == "time_scale":
        if set(rest) != {"value"}:
            raise MessageError('a time_scale message is {"type": "time_scale", "value": number}')
        return kind, {"value": _number(rest["value"], "value", *TIME_SCALE_RANGE)}
    if kind == "reset":
        if rest:
            raise MessageError('a reset message is {"type": "reset"} with no other fields')
        return kind, {}
    raise MessageError(f"unknown message type {json.dumps(kind)[:40]}; "
                       "known: controls, pause, time_scale, reset")


class FlightSimulator:
    """One aircraft flown in real time.

    Args:
      aircraft: a ``jaxflight.Aircraft``.
      airspeed: trim airspeed [m/s]; altitude: trim (and start) altitude [m].
      dt: fixed time step [s]; integrator: "semi_implicit" or "rk4" (or "euler").
    Raises:
      ValueError: bad arguments, or no trim at that airspeed and altitude (the message says
        what to change).
    """

    def __init__(self, aircraft, *, airspeed: float = 55.0, altitude: float = 1000.0, dt: float = 0.01,
                 integrator: str = "rk4"):
        import jax
        import jax.numpy as jnp

        from jaxflight.analysis.trimming import trim as solve_trim
        from jaxflight.core import api, status
        from jaxflight.core.atmosphere import ISA
        from jaxflight.core.state import Controls, State

        if integrator not in INTEGRATORS:
            raise ValueError(f"--integrator must be one of {', '.join(INTEGRATORS)}, got {integrator!r}")
        for name, value, lo in (("--dt", dt, 1e-5), ("--airspeed", airspeed, 1e-3), ("--altitude", altitude, 0.0)):
            if not (math.isfinite(value) and value >= lo):
                raise ValueError(f"{name} must be a finite number >= {lo:g}, got {value}")
        if dt > 0.05:
            raise ValueError(f"--dt must be <= 0.05 s for a real-time flight, got {dt}")
        self.aircraft = aircraft
        self.dt = float(dt)
        self.integrator = integrator
        self.trim_airspeed, self.trim_altitude = float(airspeed), float(altitude)
        trim = solve_trim(aircraft, airspeed=self.trim_airspeed, altitude=self.trim_altitude)
        if int(trim.status) != status.TRIM_STATUS.converged.value:
            raise ValueError(f"no trim for {aircraft.name} at {airspeed:g} m/s and {altitude:g} m "
                             f"({trim.describe()}); choose another --airspeed or --altitude")
        self.trim_state = jax.tree_util.tree_map(np.asarray, trim.state)
        self.trim_controls = {k: float(getattr(trim.controls, k)) for k in CONTROL_RANGES}
        self.trim_alpha_deg = math.degrees(float(trim.alpha))
        watch = np.asarray(aircraft.stall_check) > 0.5
        self._watch = watch if watch.any() else np.ones_like(watch)
        self._mass = float(aircraft.mass)
        isa = ISA()
        self._rho0 = float(isa.density(0.0))

        def advance(state, controls, n):
            def cond(carry):
                i, s = carry
                return (i < n) & (s.position[2] > 0.0) & (s.status == 0)

            def body(carry):
                i, s = carry
                return i + 1, api.step(aircraft, s, controls, self.dt, integrator=integrator)

            return jax.lax.while_loop(cond, body, (jnp.zeros((), jnp.int32), state))

        def telemetry(state, controls):
            out = api.loads(aircraft, state, controls)
            return {"airspeed": out.airspeed, "alpha_deg": out.alpha_deg, "stall": out.stall,
                    "force_body": out.force_body, "density": out.density}

        self._advance = jax.jit(advance)
        self._telemetry = jax.jit(telemetry)
        self._State, self._Controls = State, Controls
        self.time_scale = 1.0
        self.paused = False
        self.flight_time = 0.0  # simulated seconds since the server started (ACMI clock)
        self.resets = -1  # resets so far (the page re-centres its stick when this changes)
        self.reset()
        self.snapshot()  # compile both functions now, not on the first page message
        self._advance(self._state, self._controls_obj(), np.int32(1))

    # ------------------------------------------------------------------ control

    def reset(self) -> None:
        """Back to the trim point (state and controls), time 0, not crashed."""
        self._state = self._State(*(np.array(x) for x in (self.trim_state.position, self.trim_state.velocity,
                                                             self.trim_state.quaternion,
                                                             self.trim_state.angular_velocity)),
                                     np.zeros((), np.int32))
        self.controls = dict(self.trim_controls)
        self.time = 0.0
        self._debt = 0.0
        self.resets += 1

    def set_controls(self, **values) -> None:
        """Set some of the five controls (already checked by ``parse_message``)."""
        for k, v in values.items():
            lo, hi = CONTROL_RANGES[k]
            self.controls[k] = float(min(max(v, lo), hi))

    def set_time_scale(self, value: float) -> None:
        self.time_scale = float(value)

    def set_paused(self, paused: bool) -> None:
        self.paused = bool(paused)

    def apply(self, kind: str, fields: dict) -> None:
        """Apply a message that ``parse_message`` returned."""
        if kind == "controls":
            self.set_controls(**fields)
        elif kind == "pause":
            self.set_paused(fields["paused"])
        elif kind == "time_scale":
            self.set_time_scale(fields["value"])
        elif kind == "reset":
            self.reset()

    # ------------------------------------------------------------------ stepping

    @property
    def ground(self) -> bool:
        """The aircraft has reached the ground (z <= 0): the flight stops until reset."""
        return bool(float(self._state.position[2]) <= 0.0)

    @property
    def diverged(self) -> bool:
        """The state turned non-finite (status bits set): the flight stops until reset."""
        return bool(int(self._state.status) != 0)

    def _controls_obj(self):
        return self._Controls(**{k: np.float32(v) for k, v in self.controls.items()})

    def advance(self, wall_dt: float) -> int:
        """Advance by ``wall_dt`` wall-clock seconds times the time scale, in whole steps; returns steps taken."""
        if self.paused or self.ground or self.diverged:
            self._debt = 0.0
            return 0
        self._debt += min(max(float(wall_dt), 0.0), MAX_CATCH_UP) * self.time_scale
        n = int(self._debt / self.dt + 1e-9)
        if n <= 0:
            return 0
        self._debt -= n * self.dt
        taken, state = self._advance(self._state, self._controls_obj(), np.int32(n))
        self._state = state
        taken = int(taken)
        self.time += taken * self.dt
        self.flight_time += taken * self.dt
        return taken

    # ------------------------------------------------------------------ reporting

    @property
    def state(self):
        return self._state

    def snapshot(self) -> dict:
        """The state and HUD as a JSON-ready dict (the ``state`` message of the WebSocket).

        hud: airspeed [m/s] (true, calm air), altitude [m], vertical_speed [m/s], alpha_deg (mean of
        the stall-watched wing elements, the one the stall warning watches), body_alpha_deg,
        beta_deg (+ wind from the right), roll_deg, pitch_deg, heading_deg ([0, 360)),
        yaw_rate_dps (body yaw rate, + nose right), load_factor [g] (aerodynamic + thrust force
        along body z over the weight), throttle and surfaces, stall (bool).
        """
        s = self._state
        out = self._telemetry(s, self._controls_obj())
        pos, vel, q, w = (np.asarray(x, np.float64) for x in (s.position, s.velocity, s.quaternion,
                                                              s.angular_velocity))
        roll, pitch, heading = (math.degrees(float(a)) for a in euler(q))
        alpha_b, beta, _ = air_angles(q, vel)
        alpha = np.asarray(out["alpha_deg"], np.float64)
        force = np.asarray(out["force_body"], np.float64)
        hud = {
            "airspeed": float(out["airspeed"]), "altitude": float(pos[2]), "vertical_speed": float(vel[2]),
            "alpha_deg": float(alpha[self._watch].mean()), "body_alpha_deg": math.degrees(float(alpha_b)),
            "beta_deg": math.degrees(float(beta)), "roll_deg": roll, "pitch_deg": pitch,
            "heading_deg": heading % 360.0, "yaw_rate_dps": -math.degrees(float(w[2])),
            "load_factor": float(force[2]) / (self._mass * 9.80665), "stall": bool(out["stall"]),
            "density_ratio": float(out["density"]) / self._rho0, **self.controls,
        }
        return {"type": "state", "t": self.time, "position": pos.tolist(), "velocity": vel.tolist(),
                "quaternion": q.tolist(), "angular_velocity": w.tolist(), "controls": dict(self.controls),
                "hud": hud, "paused": self.paused, "time_scale": self.time_scale, "ground": self.ground,
                "diverged": self.diverged, "resets": self.resets,
                "specific_force": (force / self._mass).tolist()}

    def config(self) -> dict:
        """What the page needs once: dt, integrator, trim point and its controls, ranges."""
        return {"dt": self.dt, "integrator": self.integrator, "trim": {
            "airspeed": self.trim_airspeed, "altitude": self.trim_altitude, "alpha_deg": self.trim_alpha_deg,
            "controls": dict(self.trim_controls)}, "time_scale_range": list(TIME_SCALE_RANGE),
            "control_ranges": {k: list(v) for k, v in CONTROL_RANGES.items()}}
