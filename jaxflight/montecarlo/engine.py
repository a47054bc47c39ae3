"""The per-lane Monte Carlo model and the sharded, chunked kernel that runs it.

``LaneModel`` turns a ``Scenario`` into pure functions of ONE lane:

* ``init(key, lane)``: draws the lane's parameters and initial state from
  ``fold_in(key, lane)`` (each named quantity from its own sub-stream
  ``fold_in(lane_key, crc32(name))``, so adding a dispersion never changes
  the draws of another), and the Dryden filter's stationary start;
* ``step(params, carry, k)``: one time step ``k`` (global step index): wind
  (steady + 1-cosine gust + Dryden turbulence fed by ``fold_in(turbulence_key, k)``),
  controls (constant, schedule or the PID autopilot), one integrator step that
  also returns the loads diagnostics of its first stage, and the events; a scenario's
  ``control_rate`` runs the autopilot every ``control_every`` steps (controls held:
  ``control.hold.ZeroOrderHold``) and its turbulence ``coefficient_rate`` holds the Dryden
  coefficients over ``coefficient_every`` steps (``WindField.coefficient_every``), both keyed
  to the global step index, so lanes stay independent of the chunking;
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

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from jaxflight.control.autopilot import Autopilot, AutopilotTargets, flight_angles
from jaxflight.control.hold import ZeroOrderHold
from jaxflight.core import integrators, status, stepping
from jaxflight.core import vecmath as m
from jaxflight.core.atmosphere import ISA
from jaxflight.core.dispersion import (
    Dispersion,
    DispersionSpec,
    Distribution,
    apply_dispersion,
    group_members,
    sample_dispersion,
    stream_id,
)
from jaxflight.core.dispersion import draw as core_draw
from jaxflight.core.pytree import pytree_dataclass, static_field
from jaxflight.core.state import STATUS_BITS, Controls, initial_state
from jaxflight.core.tables import piecewise_linear
from jaxflight.environment import wind as wind_mod
from jaxflight.environment.wind import WindField
from jaxflight.montecarlo.scenario import CONTROL_NAMES, EVENT_NAMES, Dist, Scenario, resolve_trim

_DEG = math.pi / 180.0
#: Event bits (``events`` per lane), in the order of ``EVENT_NAMES``.
EVENT_BITS = {c.name: c.value for c in status.EVENTS}
NEVER = -1  #: first-event step of a lane that never had the event
AXIS = "lanes"  #: the mesh axis
MAX_INJECT = 4  #: fault injection: at most this many lanes
STAT_FIELDS = ("count", "n", "mean", "m2", "min", "max", "hist")  #: per-record / final statistics
#: Diagnostics of the latest step a lane keeps for its outputs (by output name).
TRACKED = {"load_factor": "nz", "max_load_factor": "nz_max", "min_load_factor": "nz_min", "alpha_deg": "alpha",
           "airspeed": "airspeed", "airspeed_error": "airspeed", "throttle": "throttle", "elevator": "elevator",
           "aileron": "aileron"}


def draw(dist: Dist, lane_key, name: str):
    """One lane's draw of ``dist`` from the sub-stream ``name`` (a Python float when constant).

    ``jaxflight.core.dispersion.draw``, with scenario ``Dist`` objects.
    """
    if dist.from_trim:
        raise ValueError(f"{name}: a \"trim\" value must be resolved first (montecarlo.scenario.resolve_trim)")
    return core_draw(Distribution.of(dist), lane_key, name)


def _constant_leaf(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


@jax.tree_util.register_pytree_node_class
@dataclasses.dataclass(frozen=True)
class LaneParams:
    """The per-lane data of a Monte Carlo lane: what it flies with, drawn once by ``LaneModel.init``.

    Every number is either a Python float, the same for every lane (a constant of the
    scenario: it is part of the pytree's structure, not a leaf, so it folds into the
    compiled step), or a () array drawn for the lane (float32; a leaf, batched under vmap).

    Attributes:
      dispersion: the lane's ``Dispersion`` (mass_scale, inertia_scale, thrust_scale [-];
        cg_offset 3-tuple [m], body x fwd / y port / z up; cl_scale, cl_offset, cd_scale,
        cd_offset, incidence_offset [rad]: per-element E-tuples; None where not dispersed).
      atmosphere: ``ISA(temperature_offset)`` [K].
      wind: the lane's ``WindField`` (steady 3-tuple [m/s] world frame; gust_amplitude [m/s],
        gust_start [s], gust_duration [s] or None; turbulence_key (2,) uint32 or None,
        turbulence_scale [-]; ``turbulence_start`` is None here: it only sets the initial filter
        state, in the ``Carry``).
      targets: ``AutopilotTargets`` (altitude [m], airspeed [m/s], heading [rad]); without
        the autopilot, the lane's initial altitude, airspeed and heading (for the *_error outputs).
      controls: the lane's ``Controls`` in "constant" control mode, else None.
      initial_airspeed: the drawn initial airspeed, air-relative [m/s].
    """

    dispersion: Dispersion
    atmosphere: ISA
    wind: WindField
    targets: AutopilotTargets
    controls: Controls | None = None
    initial_airspeed: float | jax.Array = 0.0

    def _parts(self):
        return (self.dispersion, self.atmosphere, self.wind, self.targets, self.controls, self.initial_airspeed)

    def tree_flatten(self):
        leaves, treedef = jax.tree_util.tree_flatten(self._parts())
        constants = tuple(x if _constant_leaf(x) else None for x in leaves)
        return [x for x in leaves if not _constant_leaf(x)], (treedef, constants)

    @classmethod
    def tree_unflatten(cls, aux, children):
        treedef, constants = aux
        drawn = iter(children)
        leaves = [next(drawn) if c is None else c for c in constants]
        return cls(*jax.tree_util.tree_unflatten(treedef, leaves))

    def replace(self, **changes) -> LaneParams:
        return dataclasses.replace(self, **changes)


@pytree_dataclass
class EventMonitor:
    """A ``Monitor`` (``jaxflight.core.protocols``): a lane's events, the step of each first event, its latest diagnostics.

    Events are evaluated every step on the state at the start of the step and
    its loads (the integrator's first evaluation); a lane with a "stop" event
    keeps that state from then on (``hold``). Its state is
    ``(events, first, last)``: int32 bits (``EVENT_BITS``), the first step of
    each event (``NEVER`` if none), and a dict of the tracked diagnostics.
    """

    ground_altitude: float = static_field(default=0.0)
    load_factor_min: float = static_field(default=-math.inf)
    load_factor_max: float = static_field(default=math.inf)
    enabled: tuple = static_field(default=())  # names of the enabled events
    stop_mask: int = static_field(default=0)
    tracked: tuple = static_field(default=())  # TRACKED values kept in ``last``
    wing: tuple = static_field(default=())  # elements averaged for the reported angle of attack
    initial_airspeed: jax.Array = 0.0

    def init(self, y):
        zero = jnp.zeros_like(y.position[2])
        start = {"nz": zero + 1.0, "nz_max": zero + 1.0, "nz_min": zero + 1.0, "alpha": zero,
                 "airspeed": zero + self.initial_airspeed, "throttle": zero, "elevator": zero, "aileron": zero}
        return (jnp.zeros((), jnp.int32), tuple(jnp.full((), NEVER, jnp.int32) for _ in EVENT_NAMES),
                {k: start[k] for k in self.tracked})

    def step(self, mstate, k, y, y_next, controls, wind, diag):
        events, first, last = mstate
        nz = diag.load_factor
        new = jnp.zeros((), jnp.int32)
        if "ground" in self.enabled:
            new = new | jnp.where(y.position[2] < self.ground_altitude, EVENT_BITS["ground"], 0)
        if "stall" in self.enabled:
            new = new | jnp.where(diag.stall, EVENT_BITS["stall"], 0)
        if "load_factor" in self.enabled:
            new = new | jnp.where((nz > self.load_factor_max) | (nz < self.load_factor_min),
                                  EVENT_BITS["load_factor"], 0)
        was_stopped = (events & self.stop_mask) != 0
        events = events | new
        first = tuple(jnp.where((f == NEVER) & ((new & EVENT_BITS[n]) != 0), k, f) for f, n in zip(first, EVENT_NAMES))
        fresh = {"nz": lambda: nz, "nz_max": lambda: jnp.maximum(last["nz_max"], nz),
                 "nz_min": lambda: jnp.minimum(last["nz_min"], nz),
                 "alpha": lambda: sum(diag.alpha_deg[e] for e in self.wing) / len(self.wing),
                 "airspeed": lambda: diag.airspeed,
                 "throttle": lambda: jnp.zeros_like(nz) + controls.throttle,
                 "elevator": lambda: jnp.zeros_like(nz) + controls.elevator,
                 "aileron": lambda: jnp.zeros_like(nz) + controls.aileron}
        last = {key: jnp.where(was_stopped, last[key], fresh[key]()) for key in last}
        return (events, first, last), (events & self.stop_mask) != 0

    def on_guard(self, mstate, newly_bad, k_start):
        events, first, last = mstate
        events = events | jnp.where(newly_bad, EVENT_BITS["nonfinite"], 0)
        first = tuple(jnp.where(newly_bad & (f == NEVER), k_start, f) if n == "nonfinite" else f
                      for f, n in zip(first, EVENT_NAMES))
        return events, first, last


@pytree_dataclass
class TimeSchedule:
    """A ``Controller`` (``jaxflight.core.protocols``): controls piecewise linear in time through a scenario's schedule."""

    times: tuple = static_field(default=())
    values: tuple = static_field(default=())  # (name, values) pairs

    def init(self, y):
        return ()

    def step(self, cstate, k, t, y, wind, dt):
        sched = dict(self.values)
        times = np.asarray(self.times, np.float64)
        out = []
        for n in CONTROL_NAMES:
            if n in sched:
                v = np.asarray(sched[n], np.float64)
                out.append(piecewise_linear(t, times, v) if len(times) > 1 else jnp.zeros_like(t) + float(v[0]))
            else:
                out.append(jnp.zeros_like(t))
        return Controls(*out), cstate


class LaneModel:
    """A scenario compiled into pure per-lane functions (see the module doc).

    Attributes (static, host side): scenario (its "trim" values resolved for
    the aircraft), aircraft (nominal), trim (the ``LevelTrim`` used, or None),
    steps, record_every, n_records, dt, output names, event masks.
    """

    def __init__(self, scenario: Scenario, aircraft=None, instrument: bool = True):
        self.instrument = instrument  # False: physics only (no events, no diagnostics), for benchmarks
        self.aircraft = scenario.load_aircraft() if aircraft is None else aircraft
        self.scenario, self.trim = resolve_trim(scenario, self.aircraft)
        scenario = self.scenario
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
        self.num_elements = ac.num_elements
        self.wing = tuple(e for e in range(ac.num_elements) if float(ac.stall_check[e]) > 0.5) or \
            tuple(range(ac.num_elements))
        env = scenario.environment
        self.turbulence = env.turbulence.model == "dryden"
        self.tracked = tuple(sorted({TRACKED[o] for o in self.outputs if o in TRACKED}))
        self.autopilot = scenario.controls.mode == "autopilot"
        self.gains = scenario.controls.gains_object(self.trim)
        # physics steps per autopilot update and per Dryden coefficient update (1: every step)
        self.control_every = scenario.controls.control_every(self.dt) if self.autopilot else 1
        self.coefficient_every = env.turbulence.coefficient_every(self.dt) if self.turbulence else 1
        # Host-side, settled here: the dispersion spec (element names resolved), every
        # quantity's distribution, and the static parts of what a lane flies with.
        self.dispersion_spec = DispersionSpec.of(scenario.dispersions)
        for group in self.dispersion_spec.elements:
            group_members(group, ac.element_names)
        c = scenario.controls
        if c.mode == "schedule":
            self.schedule = TimeSchedule(tuple(c.schedule_time), tuple((n, tuple(v)) for n, v in c.schedule))
        self.monitor = None
        if instrument:
            self.monitor = EventMonitor(
                ground_altitude=float(env.ground_altitude), load_factor_min=float(ev.load_factor_min),
                load_factor_max=float(ev.load_factor_max), enabled=tuple(n for n in EVENT_NAMES if self.enabled[n]),
                stop_mask=self.stop_mask, tracked=self.tracked, wing=self.wing)

    # ------------------------------------------------------------------ sampling

    def init(self, key, lane) -> tuple[LaneParams, stepping.Carry]:
        """``(LaneParams, Carry)`` of lane ``lane`` (an int32 scalar) of the run keyed ``key``.

        Pure: every draw comes from ``fold_in(fold_in(key, lane), stream_id(name))``; constant
        distributions give Python floats (the same for every lane, baked into the step).
        """
        scn = self.scenario
        lk = jax.random.fold_in(key, lane)
        ic = scn.initial
        env = scn.environment
        dispersion = sample_dispersion(lk, self.dispersion_spec, self.aircraft, prefix="dispersions")
        temperature_offset = draw(env.temperature_offset, lk, "environment.temperature_offset")
        w = env.wind
        speed = draw(w.speed, lk, "environment.wind.speed")
        from_h = draw(w.from_heading_deg, lk, "environment.wind.from_heading_deg")
        vert = draw(w.vertical, lk, "environment.wind.vertical")
        gust = {}
        if env.gust.enabled:
            gust = {f"gust_{f}": draw(getattr(env.gust, f), lk, f"environment.gust.{f}")
                    for f in ("amplitude", "start", "duration")}
        turbulence = {}
        if self.turbulence:
            turbulence = {
                "turbulence_scale": draw(env.turbulence.intensity_scale, lk, "environment.turbulence.intensity_scale"),
                "turbulence_key": jax.random.fold_in(lk, stream_id("environment.turbulence"))}
        wind = WindField(steady=wind_mod.steady_components(speed, from_h * _DEG, vert), **gust, **turbulence,
                         gust_direction=tuple(float(x) for x in env.gust.direction),
                         severity=env.turbulence.severity, ground_altitude=float(env.ground_altitude),
                         coefficient_every=self.coefficient_every)
        vals = {f: draw(getattr(ic, f), lk, f"initial.{f}") for f in
                ("altitude", "airspeed", "roll_deg", "pitch_deg", "heading_deg", "flight_path_angle_deg",
                 "roll_rate_deg_s", "pitch_rate_deg_s", "yaw_rate_deg_s")}
        c = scn.controls
        controls = None
        if c.mode == "constant":
            const = dict(c.constant)
            controls = Controls(*(draw(const.get(n, Dist.constant(0.0)), lk, f"controls.constant.{n}")
                                  for n in CONTROL_NAMES))

        def target(spec, initial_value, name):
            return initial_value if spec == "initial" else draw(spec, lk, f"controls.autopilot.{name}")
        if self.autopilot:
            targets = AutopilotTargets(target(c.altitude_target, vals["altitude"], "altitude_target"),
                                       target(c.airspeed_target, vals["airspeed"], "airspeed_target"),
                                       target(c.heading_target, vals["heading_deg"], "heading_target") * _DEG)
        else:
            targets = AutopilotTargets(vals["altitude"], vals["airspeed"], vals["heading_deg"] * _DEG)
        params = LaneParams(dispersion=dispersion, atmosphere=ISA(temperature_offset=temperature_offset), wind=wind,
                            targets=targets, controls=controls, initial_airspeed=vals["airspeed"])

        state = initial_state(altitude=vals["altitude"], airspeed=vals["airspeed"], roll=vals["roll_deg"] * _DEG,
                              pitch=vals["pitch_deg"] * _DEG, heading=vals["heading_deg"] * _DEG,
                              flight_path_angle=vals["flight_path_angle_deg"] * _DEG,
                              angular_velocity=(vals["roll_rate_deg_s"] * _DEG, -vals["pitch_rate_deg_s"] * _DEG,
                                                -vals["yaw_rate_deg_s"] * _DEG))
        first = self.flight(params)
        if self.turbulence:
            start = jax.random.normal(jax.random.fold_in(lk, stream_id("environment.turbulence.init")),
                                      (wind_mod.NOISE_DIM,))
            first = first.replace(environment=wind.replace(turbulence_start=start))
        if self.monitor is not None:
            first = first.replace(monitor=self.monitor.replace(initial_airspeed=vals["airspeed"]))
        carry = stepping.start(first, state)
        # The sampled airspeed (and attitude, hence angle of attack) is relative to the local air
        # at t = 0: add the steady wind, the gust and the turbulence there to the ground velocity.
        air0 = first.environment.air_at_start(carry.y, carry.environment)
        carry = carry._replace(y=carry.y._replace(velocity=m.add(carry.y.velocity, air0)))
        return params, carry

    # ------------------------------------------------------------------ what a lane flies with

    def controller(self, params: LaneParams):
        """The lane's controller: the autopilot (shared gains, per-lane targets; held over
        ``control_every`` steps when the scenario sets a lower ``control_rate``), its constant
        controls or the schedule."""
        if self.autopilot:
            autopilot = Autopilot(self.gains, params.targets)
            return autopilot if self.control_every == 1 else ZeroOrderHold(autopilot, self.control_every)
        if params.controls is not None:
            return stepping.ConstantControls(params.controls)
        return self.schedule

    def flight(self, params: LaneParams) -> stepping.Flight:
        """The ``Flight`` of a lane: the nominal aircraft and the static parts, with the lane's own parts."""
        return stepping.Flight(aircraft=self.aircraft, controller=self.controller(params), environment=params.wind,
                               dispersion=params.dispersion, monitor=self.monitor, atmosphere=params.atmosphere,
                               dt=self.dt, integrator=self.integrator)

    def lane_aircraft(self, params: LaneParams):
        """The lane's aircraft with its dispersion baked in (for analysis of one lane; the step never builds it)."""
        return apply_dispersion(self.aircraft, params.dispersion)

    # ------------------------------------------------------------------ one record

    def record(self, p, carry: stepping.Carry, k0, poison=False) -> stepping.Carry:
        """``record_every`` steps of one lane from global step ``k0``, then the per-lane guard.

        ``poison``: () bool, fault injection: the lane starts the record with a NaN velocity
        (the guard then freezes it at ``carry``, its state before the fault, and flags it).
        """
        vx = carry.y.velocity
        start = carry._replace(y=carry.y._replace(velocity=(jnp.where(poison, jnp.nan, vx[0]), vx[1], vx[2])))
        return stepping.fly_record(self.flight(p), carry, k0, self.record_every, start_from=start)[0]

    def run_plain(self, p, carry: stepping.Carry) -> stepping.Carry:
        """All steps of one lane, unguarded, unrecorded (the benchmark's "plain" physics)."""
        return stepping.fly_steps(self.flight(p), carry, 0, self.steps)[0]

    # ------------------------------------------------------------------ outputs

    def events_of(self, carry: stepping.Carry):
        """(events () int32, first tuple) of a lane (zeros without instrumentation)."""
        if not self.instrument:
            return jnp.zeros((), jnp.int32), tuple(jnp.full((), NEVER, jnp.int32) for _ in EVENT_NAMES)
        return carry.monitor[0], carry.monitor[1]

    def observe(self, p: LaneParams, carry: stepping.Carry):
        """(K,) float32 outputs of a lane (``scenario.outputs.names``); diagnostics are of the latest step."""
        y = carry.y
        last = carry.monitor[2] if self.instrument else {}
        roll, pitch, heading = flight_angles(y.quaternion)
        rad2deg = 1.0 / _DEG
        values = {
            "altitude": lambda: y.position[2],
            "altitude_error": lambda: y.position[2] - p.targets.altitude,
            "airspeed": lambda: last["airspeed"],
            "airspeed_error": lambda: last["airspeed"] - p.targets.airspeed,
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


def _state_columns(y):
    """(..., 13) position, velocity, quaternion, body rates of a ``Flat`` state (``run.STATE_COLUMNS``)."""
    return jnp.stack(list(y.position) + list(y.velocity) + list(y.quaternion) + list(y.omega), axis=-1)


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
    vrecord = jax.vmap(model.record, in_axes=(0, 0, None, 0))
    vobs = jax.vmap(model.observe)
    vevents = jax.vmap(model.events_of)

    def shard(key, start, n_total, inject):
        d = jax.lax.axis_index(AXIS)
        lanes = start + d * per + jnp.arange(per, dtype=jnp.int32)
        valid = lanes < n_total
        params, carry = vinit(key, lanes)
        inj_lane = jnp.any(lanes[:, None] == inject[None, :MAX_INJECT].astype(jnp.int32), axis=1)
        inj_record = jnp.floor(inject[MAX_INJECT] / (R * model.dt)).astype(jnp.int32)

        def record(carry, r):
            k0 = r * R
            poisoned = inj_lane & (r == inj_record)
            c = vrecord(params, carry, k0, poisoned)
            events, _ = vevents(c)
            obs = vobs(params, c)
            active = valid & ((events & model.stop_mask) == 0) & (c.status == 0)
            stats = _reduce_stats(obs, active, lo, width, bins)
            ev = jnp.stack([jnp.sum((valid & ((events & EVENT_BITS[n]) != 0)).astype(jnp.int32))
                            for n in EVENT_NAMES])
            return c, stats + (ev, obs[:S], _state_columns(c.y)[:S])

        carry, (cnt, nn, mean, m2, mn, mx, hist, ev, sample, sample_state) = jax.lax.scan(
            record, carry, jnp.arange(T, dtype=jnp.int32))
        obs = vobs(params, carry)
        events, first = vevents(carry)
        fin = _reduce_stats(obs, valid, lo, width, bins)
        fin_ev = jnp.stack([jnp.sum((valid & ((events & EVENT_BITS[n]) != 0)).astype(jnp.int32))
                            for n in EVENT_NAMES])
        status_bits = jnp.stack([jnp.sum((valid & ((carry.status & bit) != 0)).astype(jnp.int32))
                                 for bit in STATUS_BITS])
        psum = lambda x: jax.lax.psum(x, AXIS)
        out = {
            "rec_count": cnt, "rec_n": nn, "rec_mean": mean, "rec_m2": m2, "rec_min": mn, "rec_max": mx,
            "rec_hist": hist, "rec_events": psum(ev),
            **{f"fin_{f}": v for f, v in zip(STAT_FIELDS, fin)},
            "fin_events": psum(fin_ev), "fin_status": psum(status_bits),
            "sample": sample, "sample_state": sample_state,
            "lane": lanes, "obs": obs, "events": events, "first": jnp.stack(first, axis=-1),
            "status": carry.status, "state": _state_columns(carry.y),
        }
        return out

    replicated = P()
    sharded = P(AXIS)
    out_specs = {f"{p}_{f}": replicated for p in ("rec", "fin") for f in STAT_FIELDS + ("events",)}
    out_specs["fin_status"] = replicated
    out_specs.update(sample=P(None, AXIS), sample_state=P(None, AXIS), lane=sharded, obs=sharded, events=sharded, first=sharded,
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
    vplain = jax.vmap(model.run_plain)

    def shard(key, start):
        lanes = start + jax.lax.axis_index(AXIS) * per + jnp.arange(per, dtype=jnp.int32)
        params, carry = vinit(key, lanes)
        return _state_columns(vplain(params, carry).y)

    fn = jax.shard_map(shard, mesh=mesh, in_specs=(P(), P()), out_specs=P(AXIS), check_vma=False)
    return jax.jit(fn, out_shardings=NamedSharding(mesh, P(AXIS)))


__all__ = [
    "AXIS",
    "EVENT_BITS",
    "MAX_INJECT",
    "NEVER",
    "ChunkLayout",
    "EventMonitor",
    "LaneModel",
    "LaneParams",
    "TimeSchedule",
    "chunk_kernel",
    "draw",
    "make_mesh",
    "plain_kernel",
]
