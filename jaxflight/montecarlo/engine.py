"""The per-lane Monte Carlo model and the sharded, chunked kernel that runs it.

``LaneModel`` turns a ``Scenario`` into pure functions of ONE lane:

* ``init(key, lane)``: draws the lane's parameters and initial state from
  ``fold_in(key, lane)`` (each named quantity from its own sub-stream
  ``fold_in(lane_key, crc32(name))``, so adding a dispersion never changes
  the draws of another), and the Dryden filter's stationary start;
* ``step(params, carry, k)``: one time step ``k`` (global step index): wind
  (steady + 1-cosine gust + Dryden turbulence fed by ``fold_in(turbulence_key, k)``),
  controls (constant, schedule or the PID autopilot), one integrator step that
  also returns the loads diagnostics of its first stage, and the events;
* ``observe(params, carry)``: the chosen outputs of a lane.

``chunk_kernel`` lays ``chunk`` consecutive lanes over a 1-D device mesh with
``shard_map`` (lane indices are generated on the devices, so no per-lane data
crosses the host), runs ``lax.scan`` over records (and, inside, over steps),
and reduces the per-lane outputs of each record to statistics (``psum`` /
``pmin`` / ``pmax`` over the mesh axis), returned once per chunk. Lane i
depends only on (key, i): results do not depend on the chunk size, the
device count or the lane's position in the batch.

Events are evaluated every step on the state at the start of the step, with
its loads (stall flag, body-z load factor n_z = F_z / (m g): the integrator's
first evaluation, at no extra cost for Euler and semi-implicit Euler); a lane with a "stop" event keeps that state from then on.
Non-finite states are caught once per record (as ``jaxflight.rollout`` does):
the lane is frozen at its state at the start of that record and flagged.
"""

from __future__ import annotations

import math
import zlib
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from jaxflight.core import vecmath as m
from jaxflight.core import integrators
from jaxflight.environment import wind as wind_mod
from jaxflight.environment.atmosphere import ISA, STANDARD_GRAVITY
from jaxflight.control.autopilot import AutopilotState, AutopilotTargets, autopilot_from_flat, flight_angles
from jaxflight.core.dynamics import Flat, derivative, flatten_state
from jaxflight.core.stepping import _all_finite, _Rate
from jaxflight.core.state import STATUS_NONFINITE, Controls, initial_state
from jaxflight.core.tables import piecewise_linear
from jaxflight.montecarlo.scenario import CONTROL_NAMES, EVENT_NAMES, Dist, Scenario

try:  # one XLA kernel for several values, stored once (see jaxflight._math.materialize)
    from jaxflight.core.vecmath import materialize as _materialize
except ImportError:  # pragma: no cover - older core
    def _materialize(*values):
        return values

_DEG = math.pi / 180.0
#: Event bits (``events`` per lane), in the order of ``EVENT_NAMES``.
EVENT_BITS = {name: 1 << i for i, name in enumerate(EVENT_NAMES)}
NEVER = -1  #: first-event step of a lane that never had the event
AXIS = "lanes"  #: the mesh axis
MAX_INJECT = 4  #: fault injection: at most this many lanes
STAT_FIELDS = ("count", "n", "mean", "m2", "min", "max", "hist")  #: per-record / final statistics


def _stream_id(name: str) -> int:
    return zlib.crc32(name.encode()) & 0x7FFFFFFF


def draw(dist: Dist, lane_key, name: str):
    """One lane's draw of ``dist`` from the sub-stream ``name`` (a Python float when constant)."""
    if dist.is_constant:
        return float(dist.mean)
    k = jax.random.fold_in(lane_key, _stream_id(name))
    if dist.kind == "uniform":
        return dist.a + (dist.b - dist.a) * jax.random.uniform(k, ())
    if math.isfinite(dist.low) or math.isfinite(dist.high):
        lo = max((dist.low - dist.a) / dist.b, -1e4)
        hi = min((dist.high - dist.a) / dist.b, 1e4)
        return dist.a + dist.b * jax.random.truncated_normal(k, lo, hi, ())
    return dist.a + dist.b * jax.random.normal(k, ())


class _DiagRate(_Rate):
    """The simulator's rate function, keeping the loads diagnostics of its first evaluation.

    Euler and semi-implicit Euler call it on the state at the start of the step
    first, so ``first`` holds the stall flag, forces and angles of attack at
    y_k at no extra cost. (A separate ``derivative(y_k)`` call is NOT merged
    with the integrator's by XLA:CPU: it doubled the cost of a step.)
    """

    def __init__(self, *args):
        super().__init__(*args)
        self.first = None

    def __call__(self, y: Flat) -> Flat:
        d = derivative(*((self.args[0], y) + self.args[1:]))
        if self.first is None:
            self.first = d
        return d.rate


#: Integrators whose stages run inside a ``lax.scan`` (jaxflight.integrators.rk4): their first
#: evaluation cannot be captured, so the diagnostics take one more evaluation of the loads.
_SCANNED_STAGES = ("rk4",)


class Carry(NamedTuple):
    """Per-lane loop state (each leaf () per lane)."""

    y: Flat
    status: jax.Array  # core status bits (STATUS_*)
    events: jax.Array  # EVENT_BITS
    first: tuple  # first step index of each event, NEVER if none
    turb: tuple  # DrydenState or ()
    ap: tuple  # AutopilotState or ()
    last: dict  # diagnostics of the latest step


class LaneModel:
    """A scenario compiled into pure per-lane functions (see the module doc).

    Attributes (static, host side): scenario, aircraft (nominal), steps,
    record_every, n_records, dt, output names, event masks.
    """

    def __init__(self, scenario: Scenario, aircraft=None, instrument: bool = True):
        self.scenario = scenario
        self.instrument = instrument  # False: physics only (no events, no diagnostics), for benchmarks
        self.aircraft = scenario.load_aircraft() if aircraft is None else aircraft
        sim = scenario.simulation
        self.dt = float(sim.dt)
        self.steps = sim.steps
        self.record_every = sim.record_every
        self.n_records = self.steps // self.record_every
        self.integrator = sim.integrator
        integrators.get(self.integrator)
        self.outputs = tuple(scenario.outputs.names)
        ev = scenario.events
        self.stop_mask = sum(EVENT_BITS[n] for n in EVENT_NAMES
                             if getattr(ev, n).enabled and getattr(ev, n).action == "stop")
        self.enabled = {n: getattr(ev, n).enabled for n in EVENT_NAMES}
        ac = self.aircraft
        names = ac.element_names
        self.num_elements = ac.num_elements
        self.wing = [e for e in range(ac.num_elements) if float(ac.stall_check[e]) > 0.5] or list(range(ac.num_elements))
        # element dispersion groups -> per element (group index, group)
        self.element_groups = []
        for gi, g in enumerate(scenario.dispersions.elements):
            members = list(range(ac.num_elements)) if "all" in g.elements else [names.index(n) for n in g.elements]
            self.element_groups.append((gi, g, members))
        self.turbulence = scenario.environment.turbulence.model == "dryden"
        # diagnostics of the latest step carried for the outputs (nz also feeds the load-factor event)
        need = {"load_factor": "nz", "max_load_factor": "nz_max", "min_load_factor": "nz_min", "alpha_deg": "alpha",
                "airspeed": "airspeed", "airspeed_error": "airspeed", "throttle": "throttle",
                "elevator": "elevator", "aileron": "aileron"}
        self.tracked = tuple(sorted({need[o] for o in self.outputs if o in need}))
        self.autopilot = scenario.controls.mode == "autopilot"
        self.gains = scenario.controls.gains_object()

    # ------------------------------------------------------------------ sampling

    def init(self, key, lane):
        """Parameters and initial carry of lane ``lane`` (an int32 scalar) of the run keyed ``key``."""
        scn = self.scenario
        lk = jax.random.fold_in(key, lane)
        ic = scn.initial
        p = {}
        d = scn.dispersions
        for name in ("mass_scale", "inertia_scale", "cg_shift_x", "cg_shift_y", "cg_shift_z", "thrust_scale"):
            p[name] = draw(getattr(d, name), lk, f"dispersions.{name}")
        for gi, g, members in self.element_groups:
            for field in ("cl_scale", "cl_offset", "cd_scale", "cd_offset", "incidence_deg"):
                dist = getattr(g, field)
                for e in members:
                    stream = f"dispersions.elements[{gi}].{field}" + ("" if g.shared else f"[{e}]")
                    p[f"{field}[{e}]"] = draw(dist, lk, stream)
        env = scn.environment
        p["temperature_offset"] = draw(env.temperature_offset, lk, "environment.temperature_offset")
        w = env.wind
        speed = draw(w.speed, lk, "environment.wind.speed")
        from_h = draw(w.from_heading_deg, lk, "environment.wind.from_heading_deg")
        vert = draw(w.vertical, lk, "environment.wind.vertical")
        p["wind_x"], p["wind_y"], p["wind_z"] = _steady(speed, from_h * _DEG, vert)
        if env.gust.enabled:
            p["gust_amplitude"] = draw(env.gust.amplitude, lk, "environment.gust.amplitude")
            p["gust_start"] = draw(env.gust.start, lk, "environment.gust.start")
            p["gust_duration"] = draw(env.gust.duration, lk, "environment.gust.duration")
        if self.turbulence:
            p["turbulence_scale"] = draw(env.turbulence.intensity_scale, lk, "environment.turbulence.intensity_scale")
            p["turbulence_key"] = jax.random.fold_in(lk, _stream_id("environment.turbulence"))
        vals = {f: draw(getattr(ic, f), lk, f"initial.{f}") for f in
                ("altitude", "airspeed", "roll_deg", "pitch_deg", "heading_deg", "flight_path_angle_deg",
                 "roll_rate_deg_s", "pitch_rate_deg_s", "yaw_rate_deg_s")}
        c = scn.controls
        if c.mode == "constant":
            const = dict(c.constant)
            for n in CONTROL_NAMES:
                p[f"control.{n}"] = draw(const.get(n, Dist.constant(0.0)), lk, f"controls.constant.{n}")

        def target(spec, initial_value, name):
            return initial_value if spec == "initial" else draw(spec, lk, f"controls.autopilot.{name}")
        if self.autopilot:
            p["target_altitude"] = target(c.altitude_target, vals["altitude"], "altitude_target")
            p["target_airspeed"] = target(c.airspeed_target, vals["airspeed"], "airspeed_target")
            p["target_heading"] = target(c.heading_target, vals["heading_deg"], "heading_target") * _DEG
        else:
            p["target_altitude"] = vals["altitude"]
            p["target_airspeed"] = vals["airspeed"]
            p["target_heading"] = vals["heading_deg"] * _DEG
        # Python floats (constants) are baked into the step; only drawn values become per-lane arrays.
        self.const = {k: v for k, v in p.items() if isinstance(v, float)}
        lane_params = {k: v for k, v in p.items() if not isinstance(v, float)}

        state = initial_state(altitude=vals["altitude"], airspeed=vals["airspeed"], roll=vals["roll_deg"] * _DEG,
                              pitch=vals["pitch_deg"] * _DEG, heading=vals["heading_deg"] * _DEG,
                              flight_path_angle=vals["flight_path_angle_deg"] * _DEG,
                              angular_velocity=(vals["roll_rate_deg_s"] * _DEG, -vals["pitch_rate_deg_s"] * _DEG,
                                                -vals["yaw_rate_deg_s"] * _DEG))
        # The sampled airspeed (and attitude, hence angle of attack) is relative to the local air
        # at t = 0: add the steady wind, the gust and the turbulence there to the ground velocity.
        y = flatten_state(state)
        wind0 = (p["wind_x"], p["wind_y"], p["wind_z"])
        env = scn.environment
        if env.gust.enabled:
            g0 = wind_mod.one_minus_cosine(0.0, p["gust_start"], p["gust_duration"], p["gust_amplitude"])
            wind0 = m.add(wind0, m.scale(g0, env.gust.direction))
        zero = jnp.zeros((), jnp.float32)
        turb = ()
        if self.turbulence:
            n0 = jax.random.normal(jax.random.fold_in(lk, _stream_id("environment.turbulence.init")),
                                   (wind_mod.NOISE_DIM,))
            turb0 = wind_mod.dryden_stationary(n0)
            turb = tuple(turb0)
            params0 = wind_mod.dryden_parameters(y.position[2] - env.ground_altitude, env.turbulence.severity,
                                                 p["turbulence_scale"])
            wind0 = m.add(wind0, m.quat_rotate(y.quaternion, wind_mod.dryden_output(turb0, params0)))
        y = y._replace(velocity=m.add(y.velocity, wind0))
        ap = (zero, zero) if self.autopilot else ()
        start = {"nz": zero + 1.0, "nz_max": zero + 1.0, "nz_min": zero + 1.0, "alpha": zero,
                 "airspeed": zero + vals["airspeed"], "throttle": zero, "elevator": zero, "aileron": zero}
        last = {k: start[k] for k in self.tracked}
        carry = Carry(y, jnp.zeros((), jnp.int32), jnp.zeros((), jnp.int32),
                      tuple(jnp.full((), NEVER, jnp.int32) for _ in EVENT_NAMES), turb, ap, last)
        return lane_params, carry

    def params(self, lane_params):
        """All parameters of a lane: the constants (Python floats) and its drawn values."""
        return {**self.const, **lane_params}

    # ------------------------------------------------------------------ the aircraft of a lane

    def lane_aircraft(self, p):
        """The nominal aircraft with this lane's dispersions (built inside the step so XLA fuses it)."""
        ac = self.aircraft
        ms, isc = p["mass_scale"], p["inertia_scale"]
        changes = {"mass": ac.mass * ms, "inertia": ac.inertia * (ms * isc),
                   "inertia_inv": ac.inertia_inv / (ms * isc), "max_thrust": ac.max_thrust * p["thrust_scale"],
                   # a propeller's thrust scales with power and static thrust together
                   "power": ac.power * p["thrust_scale"], "static_thrust": ac.static_thrust * p["thrust_scale"]}
        dcg = jnp.stack([p["cg_shift_x"], p["cg_shift_y"], p["cg_shift_z"]])
        changes["r"] = ac.r - dcg[None, :]
        changes["cg"] = ac.cg + dcg
        if self.element_groups:
            cl, cd, inc = [], [], []
            for e in range(ac.num_elements):
                get = lambda f, default: p.get(f"{f}[{e}]", default)  # noqa: B023
                cl.append(ac.tables.cl[e] * get("cl_scale", 1.0) + get("cl_offset", 0.0))
                cd.append(ac.tables.cd[e] * get("cd_scale", 1.0) + get("cd_offset", 0.0))
                inc.append(ac.incidence[e] + get("incidence_deg", 0.0) * _DEG)
            changes["tables"] = ac.tables.replace(cl=jnp.stack(cl), cd=jnp.stack(cd))
            changes["incidence"] = jnp.stack(inc)
        return ac.replace(**changes)

    # ------------------------------------------------------------------ one step

    def step(self, p, carry: Carry, k):
        """Advance one lane by one step; ``k`` is the global step index (int32, not batched)."""
        scn = self.scenario
        p = self.params(p)
        dt = self.dt
        t = k.astype(jnp.float32) * dt
        y = carry.y
        aircraft = self.lane_aircraft(p)
        atmosphere = ISA(temperature_offset=p["temperature_offset"])
        wind = (p["wind_x"], p["wind_y"], p["wind_z"])
        if scn.environment.gust.enabled:
            g = wind_mod.one_minus_cosine(t, p["gust_start"], p["gust_duration"], p["gust_amplitude"])
            wind = m.add(wind, m.scale(g, scn.environment.gust.direction))
        turb = carry.turb
        if self.turbulence:
            v_rel = m.add(y.velocity, m.scale(-1.0, wind))
            speed = m.safe_sqrt(m.dot(v_rel, v_rel), 0.0)
            params = wind_mod.dryden_parameters(y.position[2] - scn.environment.ground_altitude,
                                                scn.environment.turbulence.severity, p["turbulence_scale"])
            noise = jnp.stack(_materialize(*wind_mod.step_noise(p["turbulence_key"], k)))
            state, gust_body = wind_mod.dryden_step(wind_mod.DrydenState(*turb), noise, dt, speed, params)
            turb = tuple(state)
            wind = m.add(wind, m.quat_rotate(y.quaternion, gust_body))
        ap = carry.ap
        if self.autopilot:
            targets = AutopilotTargets(p["target_altitude"], p["target_airspeed"], p["target_heading"])
            u, ap_state = autopilot_from_flat(self.gains, AutopilotState(*ap), targets, y, wind, dt)
            ap = (ap_state.altitude_integral, ap_state.airspeed_integral)
        elif scn.controls.mode == "constant":
            u = Controls(*(p[f"control.{n}"] for n in CONTROL_NAMES))
        else:
            u = self._scheduled(t)
        # Store controls and wind once per step: each is read by every element's loads, and
        # XLA:CPU would otherwise recompute the autopilot and the turbulence in each of them.
        stored = _materialize(*wind, u.throttle, u.aileron, u.elevator, u.rudder, u.flap)
        wind, u = tuple(stored[:3]), Controls(*stored[3:])
        # Loads diagnostics at the start of the step: the integrator's own first evaluation
        # (Euler, semi-implicit Euler); RK4's stages run in a lax.scan, so one more evaluation there.
        if self.integrator in _SCANNED_STAGES:
            diag = derivative(aircraft, y, u, atmosphere, wind, STANDARD_GRAVITY)
            y_new = integrators.get(self.integrator)(_Rate(aircraft, u, atmosphere, wind, STANDARD_GRAVITY), y, dt)
        else:
            rate = _DiagRate(aircraft, u, atmosphere, wind, STANDARD_GRAVITY)
            y_new = integrators.get(self.integrator)(rate, y, dt)
            diag = rate.first
        if not self.instrument:
            return carry._replace(y=y_new, turb=turb, ap=ap)

        # events at the start of the step
        ev = scn.events
        nz = diag.force_body[2] / (aircraft.mass * STANDARD_GRAVITY)
        new = jnp.zeros((), jnp.int32)
        if self.enabled["ground"]:
            new = new | jnp.where(y.position[2] < scn.environment.ground_altitude, EVENT_BITS["ground"], 0)
        if self.enabled["stall"]:
            new = new | jnp.where(diag.stall, EVENT_BITS["stall"], 0)
        if self.enabled["load_factor"]:
            new = new | jnp.where((nz > ev.load_factor_max) | (nz < ev.load_factor_min), EVENT_BITS["load_factor"], 0)
        was_stopped = (carry.events & self.stop_mask) != 0
        events = carry.events | new
        first = tuple(jnp.where((f == NEVER) & ((new & EVENT_BITS[n]) != 0), k, f)
                      for f, n in zip(carry.first, EVENT_NAMES))
        stopped = (events & self.stop_mask) != 0
        y_next = jax.tree_util.tree_map(lambda a, b: jnp.where(stopped, a, b), y, y_new)

        fresh = {}
        need = self.tracked
        if "nz" in need:
            fresh["nz"] = nz
        if "nz_max" in need:
            fresh["nz_max"] = jnp.maximum(carry.last["nz_max"], nz)
        if "nz_min" in need:
            fresh["nz_min"] = jnp.minimum(carry.last["nz_min"], nz)
        if "alpha" in need:
            fresh["alpha"] = sum(diag.alpha_deg[e] for e in self.wing) / len(self.wing)
        if "airspeed" in need:
            v_air = m.add(y.velocity, m.scale(-1.0, wind))
            fresh["airspeed"] = m.safe_sqrt(m.dot(v_air, v_air), 0.0)
        for name in ("throttle", "elevator", "aileron"):
            if name in need:
                fresh[name] = jnp.zeros_like(nz) + getattr(u, name)
        last = {key: jnp.where(was_stopped, carry.last[key], fresh[key]) for key in carry.last}
        return Carry(y_next, carry.status, events, first, turb, ap, last)

    def _scheduled(self, t):
        c = self.scenario.controls
        times = np.asarray(c.schedule_time, np.float64)
        sched = dict(c.schedule)
        vals = []
        for n in CONTROL_NAMES:
            if n in sched:
                v = np.asarray(sched[n], np.float64)
                vals.append(piecewise_linear(t, times, v) if len(times) > 1 else jnp.float32(v[0]))
            else:
                vals.append(jnp.float32(0.0))
        return Controls(*vals)

    def guard(self, old: Carry, new: Carry, k_start) -> Carry:
        """Once per record: freeze a lane whose float state went non-finite at its record-start state, flag it."""
        ok = _all_finite((new.y, new.turb, new.ap, new.last))
        healthy = old.status == 0
        advance = ok & healthy
        keep = lambda a, b: jax.tree_util.tree_map(lambda x, z: jnp.where(advance, x, z), a, b)
        bad = ~ok & healthy
        status = old.status | jnp.where(bad, STATUS_NONFINITE, 0).astype(jnp.int32)
        bit = EVENT_BITS["nonfinite"]
        events = new.events | jnp.where(bad, bit, 0)
        first = tuple(jnp.where(bad & (f == NEVER), k_start, f) if n == "nonfinite" else f
                      for f, n in zip(new.first, EVENT_NAMES))
        return Carry(keep(new.y, old.y), status, events, first, keep(new.turb, old.turb), keep(new.ap, old.ap),
                     keep(new.last, old.last))

    # ------------------------------------------------------------------ outputs

    def observe(self, p, carry: Carry):
        """(K,) float32 outputs of a lane (``scenario.outputs.names``); diagnostics are of the latest step."""
        p = self.params(p)
        y, last = carry.y, carry.last
        roll, pitch, heading = flight_angles(y.quaternion)
        rad2deg = 1.0 / _DEG
        values = {
            "altitude": lambda: y.position[2],
            "altitude_error": lambda: y.position[2] - p["target_altitude"],
            "airspeed": lambda: last["airspeed"],
            "airspeed_error": lambda: last["airspeed"] - p["target_airspeed"],
            "vertical_speed": lambda: y.velocity[2],
            "roll_deg": lambda: roll * rad2deg,
            "pitch_deg": lambda: pitch * rad2deg,
            "heading_deg": lambda: heading * rad2deg,
            "alpha_deg": lambda: last["alpha"],
            "load_factor": lambda: last["nz"],
            "max_load_factor": lambda: last["nz_max"],
            "min_load_factor": lambda: last["nz_min"],
            "distance": lambda: m.safe_sqrt(y.position[0] ** 2 + y.position[1] ** 2, 0.0),
            "throttle": lambda: last["throttle"],
            "elevator": lambda: last["elevator"],
            "aileron": lambda: last["aileron"],
            "roll_rate_deg_s": lambda: y.omega[0] * rad2deg,
            "pitch_rate_deg_s": lambda: -y.omega[1] * rad2deg,
        }
        return jnp.stack([jnp.asarray(values[n](), jnp.float32) for n in self.outputs])


def _steady(speed, from_heading, vertical):
    if all(isinstance(v, float) for v in (speed, from_heading, vertical)):
        return (-speed * math.cos(from_heading), speed * math.sin(from_heading), vertical)
    w = wind_mod.steady_wind(speed, from_heading, vertical)
    return (w[0], w[1], w[2])


# ---------------------------------------------------------------------------------------------- the kernel


class ChunkLayout(NamedTuple):
    """Static layout of one chunk: ``per_device`` lanes on each of ``devices`` devices."""

    per_device: int
    devices: int

    @property
    def chunk(self) -> int:
        return self.per_device * self.devices


def make_mesh(devices=None) -> Mesh:
    """A 1-D mesh over ``devices`` (default all of ``jax.devices()``, every host's), axis ``"lanes"``."""
    devices = jax.devices() if devices is None else list(devices)
    return Mesh(np.array(devices), (AXIS,))


def _reduce_stats(obs, active, lo, width, bins):
    """Statistics of one record over the lanes of a chunk (inside ``shard_map``; psum over devices).

    obs: (n, K) outputs; active: (n,) bool. Returns count () active lanes,
    n (K,) finite samples, mean (K,), m2 (K,) (sum of squared deviations from
    the chunk mean: two passes, no cancellation), min (K,), max (K,) and
    hist (K, bins + 2) (bin 0 underflow, bins + 1 overflow).
    """
    psum = lambda x: jax.lax.psum(x, AXIS)
    finite = jnp.isfinite(obs)
    w = active[:, None] & finite
    n = psum(jnp.sum(w.astype(jnp.int32), axis=0))
    nf = jnp.maximum(n, 1).astype(jnp.float32)
    mean = psum(jnp.sum(jnp.where(w, obs, 0.0), axis=0)) / nf
    dev = jnp.where(w, obs - mean, 0.0)
    resid = psum(jnp.sum(dev, axis=0))
    m2 = jnp.maximum(psum(jnp.sum(dev * dev, axis=0)) - resid * resid / nf, 0.0)
    mean = mean + resid / nf
    mn = jax.lax.pmin(jnp.min(jnp.where(w, obs, jnp.inf), axis=0), AXIS)
    mx = jax.lax.pmax(jnp.max(jnp.where(w, obs, -jnp.inf), axis=0), AXIS)
    idx = jnp.floor((jnp.where(finite, obs, 0.0) - lo) / width)
    idx = jnp.clip(idx, -1, bins).astype(jnp.int32) + 1
    k = obs.shape[1]
    hist = jnp.zeros((k, bins + 2), jnp.int32).at[jnp.broadcast_to(jnp.arange(k), idx.shape), idx].add(
        w.astype(jnp.int32))
    return psum(jnp.sum(active.astype(jnp.int32))), n, mean, m2, mn, mx, psum(hist)


def chunk_kernel(model: LaneModel, layout: ChunkLayout, mesh: Mesh, sample_lanes: int):
    """The jitted function ``(key, start, n_total, inject) -> outputs`` for one chunk of lanes.

    Lanes ``start .. start + chunk - 1``; lanes >= n_total are computed but
    masked out of every statistic. ``inject``: (MAX_INJECT + 1,) float32,
    lane ids (-1 = none) and, last, the time [s] at which those lanes get a
    NaN velocity (fault injection, applied at the start of a record).
    Outputs (a dict; statistics are replicated, per-lane arrays sharded):
      rec_count (T,), rec_n/rec_mean/rec_m2/rec_min/rec_max (T, K), rec_hist (T, K, B+2),
      rec_events (T, n_events) lanes with each event so far,
      fin_* the same at the end over all valid lanes, fin_events (n_events,),
      fin_status (n_status_bits,), sample (T, D*S, K), and per-lane
      lane, obs (chunk, K), events, first (chunk, n_events), status, state (chunk, 13).
    """
    scn = model.scenario
    bins = scn.outputs.bins
    ranges = np.array([scn.outputs.range_of(n) for n in model.outputs], np.float32)
    lo = jnp.asarray(ranges[:, 0])
    width = jnp.asarray((ranges[:, 1] - ranges[:, 0]) / bins)
    per = layout.per_device
    S = min(sample_lanes, per)
    T, R = model.n_records, model.record_every
    vinit = jax.vmap(model.init, in_axes=(None, 0))
    vstep = jax.vmap(model.step, in_axes=(0, 0, None))
    vguard = jax.vmap(model.guard, in_axes=(0, 0, None))
    vobs = jax.vmap(model.observe)

    def shard(key, start, n_total, inject):
        d = jax.lax.axis_index(AXIS)
        lanes = start + d * per + jnp.arange(per, dtype=jnp.int32)
        valid = lanes < n_total
        params, carry = vinit(key, lanes)
        inj_lane = jnp.any(lanes[:, None] == inject[None, :MAX_INJECT].astype(jnp.int32), axis=1)
        inj_record = jnp.floor(inject[MAX_INJECT] / (R * model.dt)).astype(jnp.int32)

        def record(carry, r):
            k0 = r * R
            vx = carry.y.velocity
            poisoned = inj_lane & (r == inj_record)
            y = carry.y._replace(velocity=(jnp.where(poisoned, jnp.nan, vx[0]), vx[1], vx[2]))
            start_carry = carry
            c = carry._replace(y=y)

            def inner(c, j):
                return vstep(params, c, k0 + j), None

            c, _ = jax.lax.scan(inner, c, jnp.arange(R, dtype=jnp.int32))
            c = vguard(start_carry, c, k0)
            obs = vobs(params, c)
            active = valid & ((c.events & model.stop_mask) == 0) & (c.status == 0)
            stats = _reduce_stats(obs, active, lo, width, bins)
            ev = jnp.stack([jnp.sum((valid & ((c.events & EVENT_BITS[n]) != 0)).astype(jnp.int32))
                            for n in EVENT_NAMES])
            return c, stats + (ev, obs[:S])

        carry, (cnt, nn, mean, m2, mn, mx, hist, ev, sample) = jax.lax.scan(record, carry,
                                                                             jnp.arange(T, dtype=jnp.int32))
        obs = vobs(params, carry)
        fin = _reduce_stats(obs, valid, lo, width, bins)
        fin_ev = jnp.stack([jnp.sum((valid & ((carry.events & EVENT_BITS[n]) != 0)).astype(jnp.int32))
                            for n in EVENT_NAMES])
        status_bits = jnp.stack([jnp.sum((valid & ((carry.status & (1 << b)) != 0)).astype(jnp.int32))
                                 for b in range(3)])
        psum = lambda x: jax.lax.psum(x, AXIS)
        out = {
            "rec_count": cnt, "rec_n": nn, "rec_mean": mean, "rec_m2": m2, "rec_min": mn, "rec_max": mx,
            "rec_hist": hist, "rec_events": psum(ev),
            **{f"fin_{f}": v for f, v in zip(STAT_FIELDS, fin)},
            "fin_events": psum(fin_ev), "fin_status": psum(status_bits),
            "sample": sample,
            "lane": lanes, "obs": obs, "events": carry.events, "first": jnp.stack(carry.first, axis=-1),
            "status": carry.status,
            "state": jnp.stack(list(carry.y.position) + list(carry.y.velocity) + list(carry.y.quaternion)
                               + list(carry.y.omega), axis=-1),
        }
        return out

    replicated = P()
    sharded = P(AXIS)
    out_specs = {f"{p}_{f}": replicated for p in ("rec", "fin") for f in STAT_FIELDS + ("events",)}
    out_specs["fin_status"] = replicated
    out_specs.update(sample=P(None, AXIS), lane=sharded, obs=sharded, events=sharded, first=sharded,
                     status=sharded, state=sharded)
    fn = jax.shard_map(shard, mesh=mesh, in_specs=(replicated, replicated, replicated, replicated),
                       out_specs=out_specs, check_vma=False)
    out_shardings = {k: NamedSharding(mesh, v) for k, v in out_specs.items()}
    return jax.jit(fn, out_shardings=out_shardings)


def plain_kernel(model: LaneModel, layout: ChunkLayout, mesh: Mesh):
    """The same per-lane physics as ``chunk_kernel`` with no events, guard, statistics or samples.

    ``(key, start) -> state`` (chunk, 13): the baseline "plain rollout" the
    benchmark compares the instrumented kernel against.
    """
    per = layout.per_device
    vinit = jax.vmap(model.init, in_axes=(None, 0))
    vstep = jax.vmap(model.step, in_axes=(0, 0, None))

    def shard(key, start):
        lanes = start + jax.lax.axis_index(AXIS) * per + jnp.arange(per, dtype=jnp.int32)
        params, carry = vinit(key, lanes)

        def inner(c, k):
            return vstep(params, c, k), None

        carry, _ = jax.lax.scan(inner, carry, jnp.arange(model.steps, dtype=jnp.int32))
        y = carry.y
        return jnp.stack(list(y.position) + list(y.velocity) + list(y.quaternion) + list(y.omega), axis=-1)

    fn = jax.shard_map(shard, mesh=mesh, in_specs=(P(), P()), out_specs=P(AXIS), check_vma=False)
    return jax.jit(fn, out_shardings=NamedSharding(mesh, P(AXIS)))


__all__ = [
    "AXIS",
    "EVENT_BITS",
    "MAX_INJECT",
    "NEVER",
    "Carry",
    "ChunkLayout",
    "LaneModel",
    "chunk_kernel",
    "draw",
    "make_mesh",
    "plain_kernel",
]
