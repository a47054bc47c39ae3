"""Evaluation rollouts of a controller in a flight environment, and the PID autopilot as a controller.

A controller is a pair of pure functions for ONE lane::

    init(env_state) -> carry
    act(carry, env_state, key) -> (Controls, carry)

``evaluate`` resets ``n`` lanes from one key, flies each for at most ``steps``
control steps WITHOUT auto-reset (a terminated lane is frozen and collects no
more reward) and returns per-lane returns, lengths, termination reasons and,
optionally, a trajectory for plots. Every controller goes through
``env.step_controls``: the PID and a policy see the same aircraft, targets,
wind and turbulence for the same key, and the same reward.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxflight.analysis.trim_cache import trimmed_gains
from jaxflight.control.autopilot import AutopilotGains, AutopilotState, autopilot, flight_angles
from jaxflight.envs.core import FlightEnv, air_data, quat4


class Controller(NamedTuple):
    """``init(env_state) -> carry``; ``act(carry, env_state, key) -> (Controls, carry)`` (one lane)."""

    init: Callable
    act: Callable


#: The PID baseline's gains beyond the defaults: heading hold on (1 rad of bank per rad of error).
PID_GAINS = {"k_heading": 1.0}


def pid_controller(env: FlightEnv, gains: AutopilotGains | None = None) -> Controller:
    """The PID autopilot (``jaxflight.control.autopilot``) flying ``env``'s targets at the control rate.

    Full authority. It reads what the policy reads (altitude, vertical speed,
    pitot airspeed in the turbulent air, attitude, body rates) and integrates
    over ``env.control_dt``. Default gains: ``PID_GAINS`` with the feed-forward
    of the environment's trim (``env.trim``, from the solver).
    """
    if gains is None:
        gains = trimmed_gains(env.aircraft, env.trim.airspeed, env.trim.altitude, **PID_GAINS)
    def init(state):
        zero = jnp.zeros((), jnp.float32)
        return AutopilotState(zero, zero)

    def act(carry, state, key):
        ps = state.pipeline_state
        fl = ps.flight
        speed, _, _ = air_data(fl, ps.air)
        roll, pitch, heading = flight_angles(quat4(fl.quaternion))
        w = fl.angular_velocity
        return autopilot(gains, carry, env.autopilot_targets(state), altitude=fl.position[2],
                         vertical_speed=fl.velocity[2], airspeed=speed, roll=roll, pitch=pitch, heading=heading,
                         p=w[0], q=-w[1], r=-w[2], dt=env.control_dt)

    return Controller(init, act)


def policy_controller(policy: Callable, env: FlightEnv) -> Controller:
    """A brax policy ``(obs, key) -> (action, extras)`` as a controller (actions through ``env.action_to_controls``)."""
    def init(state):
        return ()

    def act(carry, state, key):
        action, _ = policy(state.obs, key)
        return env.action_to_controls(action), carry

    return Controller(init, act)


class Evaluation(NamedTuple):
    """Per-lane results of ``evaluate`` (leading axis n).

    returns: (n,) sum of rewards until termination or ``steps``.
    lengths: (n,) control steps flown.
    terminated: (n,) bool, ended before the step limit (a failure, or ``finished`` for waypoints).
    reasons: dict name -> (n,) bool, which termination fired (ground, stall_spin, out_of_box,
      nonfinite, and finished where the task has it).
    trajectory: None, or a dict of (n, steps) arrays: time [s], altitude_error [m],
      heading_error_deg, airspeed_error [m/s], reward, throttle, elevator, aileron, alive.
    """

    returns: jax.Array
    lengths: jax.Array
    terminated: jax.Array
    reasons: dict
    trajectory: dict | None

    def summary(self) -> dict:
        """Host-side means: return (mean, std), length, fraction terminated per reason."""
        import numpy as np

        r = np.asarray(self.returns)
        return {"return_mean": float(r.mean()), "return_std": float(r.std()),
                "length_mean": float(np.asarray(self.lengths).mean()),
                "terminated": float(np.asarray(self.terminated).mean()),
                **{f"terminated_{k}": float(np.asarray(v).mean()) for k, v in self.reasons.items()}}


@functools.partial(jax.jit, static_argnames=("env", "controller", "n", "steps", "record"))
def evaluate(env: FlightEnv, controller: Controller, key, *, n: int, steps: int, record: bool = False) -> Evaluation:
    """Fly ``n`` lanes (reset from ``split(key, n)``) for up to ``steps`` control steps.

    Args:
      env: a ``FlightEnv`` (static: hashed by identity).
      controller: a ``Controller`` (static).
      key: PRNG key; lane i is reset from ``jax.random.split(key, n)[i]`` and
        samples its policy noise from another stream.
      n, steps: lanes and control steps (static); record: keep the trajectory.
    """
    k_reset, k_act = jax.random.split(key)
    reset_keys = jax.random.split(k_reset, n)
    names = env.terminations

    def lane(reset_key, act_key):
        s0 = env.reset(reset_key)
        c0 = controller.init(s0)

        def body(carry, t):
            state, c, ret, length, done, why = carry
            u, c_new = controller.act(c, state, jax.random.fold_in(act_key, t))
            new = env.step_controls(state, u)
            alive = ~done
            ret = ret + jnp.where(alive, new.reward, 0.0)
            length = length + alive.astype(jnp.int32)
            why = {k: why[k] | (alive & (new.metrics[k] > 0.5)) for k in names}
            keep = lambda a, b: jax.tree_util.tree_map(lambda x, y: jnp.where(done, x, y), a, b)
            state, c = keep(state, new), keep(c, c_new)
            done = done | (new.done > 0.5)
            rec = None
            if record:
                rec = {"time": (t + 1) * env.control_dt, "reward": jnp.where(alive, new.reward, 0.0),
                       "throttle": u.throttle, "elevator": u.elevator, "aileron": u.aileron, "alive": alive,
                       **{k: new.metrics[k] for k in ("altitude_error", "heading_error_deg", "airspeed_error")
                          if k in new.metrics}}
            return (state, c, ret, length, done, why), rec

        zero = jnp.zeros((), jnp.float32)
        why0 = {k: jnp.zeros((), bool) for k in names}
        carry = (s0, c0, zero, jnp.zeros((), jnp.int32), jnp.zeros((), bool), why0)
        (_, _, ret, length, done, why), rec = jax.lax.scan(body, carry, jnp.arange(steps))
        return ret, length, done, why, rec

    ret, length, done, why, rec = jax.vmap(lane)(reset_keys, jax.random.split(k_act, n))
    return Evaluation(ret, length, done, why, rec)
