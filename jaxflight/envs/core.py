"""What every flight environment shares: the lane's physics, turbulence, actions, attitude observations, termination.

``FlightEnv`` is a ``brax.envs.base.Env`` for ONE aircraft (brax's wrappers
vmap it). Task subclasses (``LevelFlight``, ``WaypointFollow``) add their
targets, observations and rewards through four hooks (``_sample_task``,
``_task_observation``, ``_task_reward``, ``autopilot_targets``).

Time: one ``step`` (one action) is ``substeps`` simulator steps of ``dt``
(default 5 x 0.02 s: control at 10 Hz) with the semi-implicit Euler
integrator (measured: over 60 s of trimmed flight of the seed's plane, Euler,
semi-implicit Euler and RK4 at dt = 0.01, 0.02 and 0.05 s all stay within
0.2 m of the start altitude and agree to 0.1 m). Controls are held over the substeps.

Air: ISA atmosphere, a steady wind (speed uniform in [0, ``wind_speed_max``]
from a uniform direction, drawn at reset) plus MIL-F-8785C Dryden turbulence
(``jaxflight.wind``: exact discretisation, counter-based noise
``step_noise(key, k)``), updated every simulator step from the lane's airspeed
and height. Airspeeds are relative to the local air (what a pitot sees).

Actions: (4,) in [-1, 1] (clipped), deflections about the level trim of the
environment's aircraft at ``trim_airspeed``, ``trim_altitude`` (default 55 m/s,
1000 m; solved by ``jaxflight.analysis.trim_cache.level_trim``, never typed)::

    throttle = clip(throttle_trim + 0.15 a[0], 0, 1)
    aileron  = clip(0.5 a[1], -1, 1)                 (+ rolls right)
    elevator = clip(elevator_trim + 0.5 a[2], -1, 1) (+ trailing edge down = nose down)
    rudder   = clip(0.5 a[3], -1, 1)                 (+ yaws right)
    flap     = 0

``step_controls(state, controls)`` takes ``jaxflight.Controls`` directly (full
authority); it is how the PID baseline flies the same environment and reward.

Termination (``done`` = 1; ``state.metrics`` counts the reason):

* ``ground``: altitude <= ``ground_altitude`` (ground contact);
* ``stall_spin``: the stall flag (a main-wing element past its critical
  angle of attack, ``jaxflight.core.aero``) while the body rate |omega| exceeds
  ``spin_rate`` (default 1 rad/s = 57 deg/s), or the stall flag held
  continuously for ``stall_time_limit`` (default 3 s);
* ``out_of_box``: |x| or |y| beyond ``box_half_width`` [m] from the start, altitude
  above ``ceiling``, or a task's own limit (level flight: altitude error > 200 m);
* ``nonfinite``: the simulator flagged the lane (``State.status`` != 0).

State layout (brax ``State``): ``pipeline_state`` is a ``FlightPipelineState``
(what evolves within an episode; brax's ``AutoResetWrapper`` restores the
first one at an episode's end); ``info`` holds what is fixed per lane:
``dispersion`` (the lane's ``jaxflight.core.dispersion.Dispersion`` from the
nominal aircraft, applied inside the step), ``wind`` (steady
wind), ``turbulence_key``, the task's targets, and ``sim_step`` (a step
counter that is NOT reset, so each episode of a lane sees fresh turbulence).
Under auto-reset a lane keeps its aircraft and targets from episode to episode
(brax's convention: the first state is reused); ``reset`` with a new key draws
new ones.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from brax.envs.base import Env
from brax.envs.base import State as EnvState

from jaxflight.analysis.trim_cache import level_trim
from jaxflight.control.autopilot import AutopilotTargets, flight_angles
from jaxflight.core import downwash, integrators, status, stepping
from jaxflight.core import vecmath as m
from jaxflight.core.aircraft import Aircraft
from jaxflight.core.atmosphere import ISA
from jaxflight.core.dispersion import DispersionSpec
from jaxflight.core.dynamics import flatten_state, unflatten_state
from jaxflight.core.pytree import pytree_dataclass
from jaxflight.core.state import Controls, State, initial_state
from jaxflight.environment import wind as wind_mod
from jaxflight.envs.randomization import DispersionSampler, default_dispersions
from jaxflight.io.aircraft_file import bourg

_DEG = math.pi / 180.0
#: Authority of each action component (throttle, aileron, elevator, rudder) about the trim.
ACTION_SCALE = (0.15, 0.5, 0.5, 0.5)
ACTION_SIZE = 4
#: Size of ``attitude_observation``.
ATTITUDE_OBS = 8
#: Why an episode ends, every environment (module doc; ``state.metrics`` keys, in this order); a task
#: may add its own after them (``WaypointFollow``: "finished"). The codes, values and messages:
#: ``core.status.TERMINATIONS``.
TERMINATIONS = tuple(c.name for c in status.TERMINATIONS if c.name != "finished")


@pytree_dataclass
class FlightPipelineState:
    """What evolves in one lane's episode (brax ``pipeline_state``).

    Attributes:
      flight: ``jaxflight.State`` of the aircraft (world NWU frame, SI).
      turbulence: ``jaxflight.wind.DrydenState`` (() leaves), normalised filter states.
      air: (3,) world-frame air velocity at the end of the last substep (steady + turbulence) [m/s].
      controls: ``Controls`` applied over the last step (the PID's or the policy's).
      stall_time: () time the stall flag has been set continuously [s].
      stall: () bool, stall flag at the start of the last simulator step (of the last action).
      time: () time since reset [s].
      task: dict of task-specific arrays (e.g. the waypoint index).
    """

    flight: State
    turbulence: wind_mod.DrydenState
    air: jax.Array
    controls: Controls
    stall_time: jax.Array
    stall: jax.Array
    time: jax.Array
    task: dict


def action_to_controls(action, trim: tuple) -> Controls:
    """(4,) action in [-1, 1] (clipped) -> ``Controls`` about ``trim`` (4 floats; see the module doc)."""
    a = jnp.clip(jnp.asarray(action, jnp.float32), -1.0, 1.0)
    c = [trim[i] + ACTION_SCALE[i] * a[..., i] for i in range(ACTION_SIZE)]
    return Controls(throttle=jnp.clip(c[0], 0.0, 1.0), aileron=jnp.clip(c[1], -1.0, 1.0),
                    elevator=jnp.clip(c[2], -1.0, 1.0), rudder=jnp.clip(c[3], -1.0, 1.0),
                    flap=jnp.zeros_like(c[0]))


def controls_to_action(controls: Controls, trim: tuple):
    """Inverse of ``action_to_controls`` (not clipped: full-authority controls may map beyond [-1, 1])."""
    u = (controls.throttle, controls.aileron, controls.elevator, controls.rudder)
    return jnp.stack([(jnp.asarray(u[i], jnp.float32) - trim[i]) / ACTION_SCALE[i]
                      for i in range(ACTION_SIZE)], axis=-1)


def quat4(q):
    """(..., 4) quaternion array -> tuple (w, x, y, z) of (...) arrays."""
    return (q[..., 0], q[..., 1], q[..., 2], q[..., 3])


def air_data(flight: State, air):
    """Airspeed and flow angles of the CG.

    Args:
      flight: ``State``; air: (3,) world-frame air velocity [m/s].
    Returns:
      (airspeed [m/s], alpha [rad], beta [rad]): alpha positive with the flow
      from below the nose, beta positive with the flow from the right (aerospace).
    """
    v_air = m.add(m.unstack(flight.velocity), m.scale(-1.0, m.unstack(air)))
    vb = m.quat_rotate_inverse(quat4(flight.quaternion), v_air)
    speed = m.safe_sqrt(m.dot(vb, vb), 1e-6)
    alpha = m.fast_atan2(-vb[2], vb[0])
    beta = m.fast_atan2(-vb[1], m.safe_sqrt(vb[0] * vb[0] + vb[2] * vb[2], 1e-6))
    return speed, alpha, beta


def attitude_observation(flight: State, air):
    """(8,) attitude block of every observation (aerospace angles and rates).

    index: quantity, frame, unit, scale
      0: sin(roll), -, -, 1;  1: cos(roll), -, -, 1;  2: sin(pitch), -, -, 1
      3: p roll rate (+ right wing down), body, rad/s, / 1
      4: q pitch rate (+ nose up), body, rad/s, / 1
      5: r yaw rate (+ nose right), body, rad/s, / 1
      6: angle of attack alpha, body/air, rad, / 0.25
      7: sideslip beta, body/air, rad, / 0.25
    """
    return jnp.stack(attitude_terms(flight, air))


def attitude_terms(flight: State, air) -> list:
    """``attitude_observation`` as a list of 8 () arrays (before stacking)."""
    roll, pitch, _ = flight_angles(quat4(flight.quaternion))
    w = flight.angular_velocity
    _, alpha, beta = air_data(flight, air)
    return [jnp.sin(roll), jnp.cos(roll), jnp.sin(pitch), w[0], -w[1], -w[2], alpha / 0.25, beta / 0.25]


class FlightEnv(Env):
    """Base class of the jaxflight brax environments (one aircraft; see the module doc).

    Args:
      aircraft: nominal ``Aircraft`` (default ``jaxflight.bourg()``).
      dispersions: a ``jaxflight.core.dispersion.DispersionSpec`` (or a Monte Carlo scenario's
        ``Dispersions``) drawn per lane at reset (default ``randomization.default_dispersions()``;
        ``DispersionSpec()`` for none).
      dt: simulator step [s]; substeps: simulator steps per action.
      integrator: "euler", "semi_implicit" or "rk4".
      turbulence: Dryden severity "light", "moderate", "severe", or None (off).
      turbulence_scale: multiplies the Dryden intensities.
      wind_speed_max: steady wind speed drawn uniformly in [0, this] [m/s].
      ground_altitude, ceiling: [m]; box_half_width: [m] (see termination).
      spin_rate: [rad/s]; stall_time_limit: [s] (stall-spin termination).
      trim_airspeed, trim_altitude: the level trim the actions are offsets from [m/s], [m].
    """

    def __init__(self, *, aircraft: Aircraft | None = None, dispersions: DispersionSpec | None = None,
                 dt: float = 0.02, substeps: int = 5, integrator: str = "semi_implicit",
                 turbulence: str | None = "light", turbulence_scale: float = 1.0, wind_speed_max: float = 5.0,
                 ground_altitude: float = 0.0, ceiling: float = 4000.0, box_half_width: float = 5000.0,
                 spin_rate: float = 1.0, stall_time_limit: float = 3.0, trim_airspeed: float = 55.0,
                 trim_altitude: float = 1000.0):
        integrators.get(integrator)
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt must be a finite step > 0 [s], got {dt}")
        if int(substeps) < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        if turbulence is not None and turbulence not in wind_mod.SEVERITIES:
            raise ValueError(f"turbulence {turbulence!r}: use one of {', '.join(wind_mod.SEVERITIES)} or None")
        self.aircraft = bourg() if aircraft is None else aircraft
        self.dispersions = default_dispersions() if dispersions is None else dispersions
        self._sampler = DispersionSampler(self.aircraft, self.dispersions)
        self.trim = level_trim(self.aircraft, trim_airspeed, trim_altitude)
        #: The trim the actions are offsets from: (throttle, aileron, elevator, rudder).
        self.action_trim = (self.trim.throttle, 0.0, self.trim.elevator, 0.0)
        self.dt, self.substeps, self.integrator = float(dt), int(substeps), integrator
        self.turbulence, self.turbulence_scale = turbulence, float(turbulence_scale)
        self.wind_speed_max = float(wind_speed_max)
        self.ground_altitude, self.ceiling, self.box_half_width = float(ground_altitude), float(ceiling), \
            float(box_half_width)
        self.spin_rate, self.stall_time_limit = float(spin_rate), float(stall_time_limit)
        self.atmosphere = ISA()

    # ------------------------------------------------------------------ brax interface

    @property
    def action_size(self) -> int:
        return ACTION_SIZE

    @property
    def observation_size(self) -> int:
        return int(self.OBSERVATION_SIZE)

    @property
    def backend(self) -> str:
        return "jaxflight"

    @property
    def control_dt(self) -> float:
        """Time per action [s]."""
        return self.dt * self.substeps

    def action_to_controls(self, action) -> Controls:
        """(4,) action in [-1, 1] -> ``Controls`` about this environment's trim."""
        return action_to_controls(action, self.action_trim)

    def controls_to_action(self, controls: Controls):
        """Inverse of ``action_to_controls`` (not clipped)."""
        return controls_to_action(controls, self.action_trim)

    def _wind_field(self, info: dict, turbulence_start=None) -> wind_mod.WindField:
        """The lane's ``WindField`` (steady wind + Dryden); ``turbulence_start``: its (5,) stationary draws."""
        steady = info["wind"]
        return wind_mod.WindField(
            steady=(steady[0], steady[1], steady[2]),
            turbulence_key=info["turbulence_key"] if self.turbulence is not None else None,
            turbulence_start=turbulence_start, turbulence_scale=self.turbulence_scale,
            severity=self.turbulence or "light", ground_altitude=self.ground_altitude)

    def reset(self, rng: jax.Array) -> EnvState:
        """A fresh episode: dispersed aircraft, initial state, wind, turbulence and task targets from ``rng``."""
        k_ac, k_init, k_wind, k_turb, k_task = jax.random.split(rng, 5)
        dispersion = self._sampler(k_ac)
        task_info, init = self._sample_task(k_task)
        kw = jax.random.split(k_wind, 2)
        speed = self.wind_speed_max * jax.random.uniform(kw[0])
        steady = wind_mod.steady_wind(speed, jax.random.uniform(kw[1], minval=-math.pi, maxval=math.pi))
        flight = initial_state(**init)
        if self.aircraft.num_lag:  # the aircraft's lag states at their steady values (the carry keeps them)
            flight = unflatten_state(downwash.with_lag(self.aircraft, flatten_state(flight)), flight.status)
        info = {"dispersion": dispersion, "wind": steady, "turbulence_key": jax.random.key_data(k_turb)
                if jnp.issubdtype(k_turb.dtype, jax.dtypes.prng_key) else k_turb,
                "sim_step": jnp.zeros((), jnp.int32), **task_info}
        # the initial airspeed and attitude are relative to the local air (steady + turbulence at t = 0)
        field = self._wind_field(info, jax.random.normal(k_init, (wind_mod.NOISE_DIM,)))
        y0 = flatten_state(flight)
        turb0 = field.init(y0)
        air = m.stack(field.air_at_start(y0, turb0))
        if self.turbulence is None:  # the pipeline keeps a (zero) filter state either way
            turb0 = wind_mod.DrydenState(*(jnp.zeros(()) for _ in range(wind_mod.NOISE_DIM)))
        flight = flight.replace(velocity=flight.velocity + air)
        zero = jnp.zeros((), jnp.float32)
        pipeline = FlightPipelineState(flight=flight, turbulence=turb0, air=air,
                                       controls=self.action_to_controls(jnp.zeros(ACTION_SIZE)), stall_time=zero,
                                       stall=jnp.zeros((), bool), time=zero, task=self._initial_task_state())
        pipeline = self._update_task_state(pipeline, info)
        obs = self._observation(pipeline, info)
        metrics = {"reward": zero, **{name: zero for name in self.METRICS}}
        return EnvState(pipeline, obs, zero, zero, metrics, info)

    def step(self, state: EnvState, action: jax.Array) -> EnvState:
        """One control step with a (4,) action in [-1, 1]."""
        return self.step_controls(state, self.action_to_controls(action))

    def step_controls(self, state: EnvState, controls: Controls) -> EnvState:
        """One control step with ``Controls`` given directly (clipped to their ranges, flap included)."""
        c = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), controls)
        controls = Controls(throttle=jnp.clip(c.throttle, 0.0, 1.0), aileron=jnp.clip(c.aileron, -1.0, 1.0),
                            elevator=jnp.clip(c.elevator, -1.0, 1.0), rudder=jnp.clip(c.rudder, -1.0, 1.0),
                            flap=jnp.clip(c.flap, -1.0, 1.0))
        prev = state.pipeline_state
        pipeline, info = self._advance(prev, state.info, controls)
        pipeline = self._update_task_state(pipeline, info)
        bits = self._termination(pipeline, info)
        reward, reward_terms = self._task_reward(prev, pipeline, info)
        done = any_flag(bits.values())
        obs = self._observation(pipeline, info)
        metrics = {"reward": reward.astype(jnp.float32), **{k: jnp.asarray(v, jnp.float32) for k, v in reward_terms.items()},
                   **{k: v.astype(jnp.float32) for k, v in bits.items()}}
        return state.replace(pipeline_state=pipeline, obs=obs, reward=reward.astype(jnp.float32),
                             done=done.astype(jnp.float32), metrics=metrics, info=info)

    # ------------------------------------------------------------------ physics

    def _advance(self, ps: FlightPipelineState, info: dict, controls: Controls):
        """``substeps`` simulator steps under ``controls`` (the core's ``fly_steps``), guarded once."""
        flight = stepping.Flight(aircraft=self.aircraft, controller=stepping.ConstantControls(controls),
                                 environment=self._wind_field(info), dispersion=info["dispersion"],
                                 atmosphere=self.atmosphere, dt=self.dt, integrator=self.integrator)
        y0 = flatten_state(ps.flight)
        carry = stepping.Carry(y0, ps.flight.status, (), ps.turbulence if self.turbulence is not None else (), ())
        keep = lambda c, out: (out.diagnostics.stall, m.stack(out.wind))
        new, (stall, air) = stepping.fly_record(flight, carry, info["sim_step"], self.substeps, keep=keep)
        stall, air = stall[-1], air[-1]
        cdt = self.control_dt
        ps = ps.replace(flight=unflatten_state(new.y, new.status),
                        turbulence=new.environment if self.turbulence is not None else ps.turbulence, air=air,
                        controls=controls, stall=stall, stall_time=jnp.where(stall, ps.stall_time + cdt, 0.0),
                        time=ps.time + cdt)
        info = {**info, "sim_step": info["sim_step"] + self.substeps}
        return ps, info

    def _termination(self, ps: FlightPipelineState, info: dict) -> dict:
        """Termination flags, {name in ``TERMINATIONS``: () bool} (a task may add its own)."""
        pos = ps.flight.position
        w = ps.flight.angular_velocity
        rate = jnp.sqrt(jnp.sum(w * w))
        out = (jnp.abs(pos[0]) > self.box_half_width) | (jnp.abs(pos[1]) > self.box_half_width) | \
            (pos[2] > self.ceiling) | self._task_out_of_box(ps, info)
        flags = (pos[2] <= self.ground_altitude,
                 (ps.stall & (rate > self.spin_rate)) | (ps.stall_time >= self.stall_time_limit),
                 out,
                 ps.flight.status != 0)
        return dict(zip(TERMINATIONS, flags, strict=True))

    def _observation(self, ps: FlightPipelineState, info: dict):
        prev = jnp.clip(self.controls_to_action(ps.controls), -3.0, 3.0)
        terms = [*self._task_observation(ps, info), *attitude_terms(ps.flight, ps.air),
                 *(prev[..., i] for i in range(ACTION_SIZE))]
        # every entry in one kernel, stacked once: XLA:CPU evaluates each entry of a stacked vector in
        # a loop of its own, repeating the attitude and air-data terms the entries share
        obs = jnp.stack(m.materialize(*terms))
        # clipped to [-10, 10]; a non-finite entry (only on a lane the simulator already flagged) reads 0
        return jnp.clip(jnp.where(jnp.isfinite(obs), obs, 0.0), -10.0, 10.0).astype(jnp.float32)

    # ------------------------------------------------------------------ task hooks

    OBSERVATION_SIZE = 0
    #: ``state.metrics`` beyond "reward": the task's terms, then ``TERMINATIONS`` and ``TASK_TERMINATIONS``.
    METRICS: tuple = ()
    #: The task's own termination flags (after ``TERMINATIONS``).
    TASK_TERMINATIONS: tuple = ()

    @property
    def terminations(self) -> tuple:
        """Names of every termination flag of this environment."""
        return TERMINATIONS + tuple(self.TASK_TERMINATIONS)

    def _sample_task(self, key):
        """(task info dict, ``initial_state`` kwargs) for one episode."""
        raise NotImplementedError

    def _initial_task_state(self) -> dict:
        return {}

    def _update_task_state(self, ps: FlightPipelineState, info: dict) -> FlightPipelineState:
        return ps

    def _task_observation(self, ps: FlightPipelineState, info: dict) -> list:
        """The task's leading observation entries, a list of () arrays."""
        raise NotImplementedError

    def _task_reward(self, prev: FlightPipelineState, ps: FlightPipelineState, info: dict):
        """(reward (), dict of per-step reward terms / errors for ``state.metrics``)."""
        raise NotImplementedError

    def _task_out_of_box(self, ps: FlightPipelineState, info: dict):
        return jnp.zeros((), bool)

    def autopilot_targets(self, state: EnvState) -> AutopilotTargets:
        """What the PID autopilot should hold now (altitude [m], airspeed [m/s], heading [rad])."""
        raise NotImplementedError


def any_flag(flags):
    """Logical or of an iterable of () bool arrays."""
    out = jnp.zeros((), bool)
    for f in flags:
        out = out | f
    return out


def control_penalty(prev: Controls, new: Controls):
    """Sum of squared control changes between two steps (normalised control units)."""
    return sum((getattr(new, f) - getattr(prev, f)) ** 2 for f in ("throttle", "aileron", "elevator", "rudder"))
