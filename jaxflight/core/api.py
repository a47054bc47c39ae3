"""The eager public API over the stepping layer: ``loads``, ``step``, ``rollout`` (and ``propeller_state``).

Each is written for ONE aircraft (batch with ``jax.vmap``). Eager calls of ``step``
and ``rollout`` validate their inputs and raise clear errors; inside ``jit``/``vmap``
problems become per-lane ``State.status`` bits. ``controller_for`` / ``environment_for``
turn ``rollout``'s ``controls`` / ``wind`` arguments into the layer's protocol objects
(``jaxflight.core.protocols``).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxflight.core import checkpointing, integrators
from jaxflight.core import vecmath as m
from jaxflight.core.aircraft import Aircraft
from jaxflight.core.atmosphere import ISA, STANDARD_GRAVITY
from jaxflight.core.dispersion import Dispersion, dispersed_mass_properties
from jaxflight.core.dynamics import derivative, flatten_state, unflatten_state
from jaxflight.core.propulsion import PropellerState, aircraft_propeller_state
from jaxflight.core.state import Controls, State
from jaxflight.core.stepping import (
    CALM,
    ConstantControls,
    Flight,
    FunctionAir,
    FunctionControls,
    ScheduledAir,
    ScheduledControls,
    SteadyAir,
    advance,
    all_finite,
    fly,
    guard,
    start,
    status_of,
)

ControlsLike = Controls | Callable[[jax.Array, State], Controls]
WindLike = jax.Array | Callable[[jax.Array, State], jax.Array] | None


class Loads(NamedTuple):
    """Loads on one aircraft at one instant.

    Attributes:
      force: (3,) world frame, aerodynamics + thrust + gravity [N].
      moment: (3,) body frame, about the CG [N m].
      stall: () bool, a stall-watched (main wing) element is past its critical angle.
      force_body: (3,) body frame, aerodynamics + thrust only [N].
      alpha_deg: (E,) angle of attack of each element [deg].
      airspeed: () speed of the CG relative to the air [m/s].
      density: () air density at the aircraft [kg/m^3].
    """

    force: jax.Array
    moment: jax.Array
    stall: jax.Array
    force_body: jax.Array
    alpha_deg: jax.Array
    airspeed: jax.Array
    density: jax.Array


def _wind_tuple(wind):
    return CALM if wind is None else m.unstack(jnp.asarray(wind))


def loads(aircraft: Aircraft, state: State, controls: Controls, *, atmosphere=None, wind=None,
          gravity: float = STANDARD_GRAVITY, dispersion: Dispersion | None = None) -> Loads:
    """Forces and moments on one aircraft (the seed's CalcAirplaneLoads, plus gravity).

    Args:
      aircraft: from ``bourg()`` / ``load_aircraft()``; dispersion: optional per-lane ``Dispersion``.
      state: its ``State``; controls: its ``Controls``.
      atmosphere: ``ISA()`` (default) or ``ConstantAtmosphere(density)``.
      wind: (3,) world-frame air velocity [m/s]; default calm.
      gravity: [m/s^2] along world -z.
    """
    atmosphere = ISA() if atmosphere is None else atmosphere
    y = flatten_state(state)
    _, d = derivative(aircraft, y, controls, atmosphere, _wind_tuple(wind), gravity, dispersion)
    weight = dispersed_mass_properties(aircraft, dispersion)[0] * gravity
    force_world = m.quat_rotate(y.quaternion, d.force_body)
    force_world = (force_world[0], force_world[1], force_world[2] - weight)
    return Loads(force=m.stack(force_world), moment=m.stack(d.moment_body), stall=d.stall,
                 force_body=m.stack(d.force_body), alpha_deg=jnp.stack(d.alpha_deg, axis=-1),
                 airspeed=d.airspeed, density=d.density)


def propeller_state(aircraft: Aircraft, state: State, controls: Controls, *, atmosphere=None, wind=None,
                    dispersion: Dispersion | None = None) -> PropellerState:
    """The table propeller's rpm, thrust, torque, power and efficiency in this state (one aircraft).

    The same numbers the loads use (``jaxflight.core.propulsion.propeller_loads``).

    Args: as ``loads``; the aircraft must have a table propeller (``Aircraft.propeller``).
    Returns:
      ``PropellerState`` (rpm [rev/min], thrust [N], torque [N m], power [W], efficiency [-], ...).
    Raises:
      ValueError: the aircraft has no table propeller.
    """
    atmosphere = ISA() if atmosphere is None else atmosphere
    y = flatten_state(state)
    v_air = m.quat_rotate_inverse(y.quaternion, m.add(y.velocity, m.scale(-1.0, _wind_tuple(wind))))
    return aircraft_propeller_state(aircraft, v_air, y.omega, controls.throttle, atmosphere.density(y.position[2]),
                                    dispersion)


def _is_concrete(*trees) -> bool:
    return not any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(trees))


def validate_inputs(state: State, dt) -> None:
    """Raise ``ValueError`` on bad concrete inputs (eager calls); a no-op under tracing."""
    if not _is_concrete(state, dt):
        return
    if not np.all(np.asarray(dt) > 0) or not np.all(np.isfinite(np.asarray(dt))):
        raise ValueError(f"dt must be a finite time step > 0 [s], got {dt}")
    for field in ("position", "velocity", "quaternion", "angular_velocity"):
        value = np.asarray(getattr(state, field))
        if not np.all(np.isfinite(value)):
            bad = np.argwhere(~np.isfinite(value))[0]
            raise ValueError(f"State.{field} is not finite at index {tuple(int(i) for i in bad)}: "
                             "give a finite initial state")
    quat_norm = np.linalg.norm(np.asarray(state.quaternion), axis=-1)
    if np.any(np.abs(quat_norm) < 1e-6):
        raise ValueError("State.quaternion has zero norm: give a unit quaternion (w, x, y, z)")


@functools.partial(jax.jit, static_argnames=("integrator",))
def _step_impl(aircraft, state, controls, dt, wind, atmosphere, gravity, dispersion, integrator):
    # checkpointed (``checkpointing.remat_step``): in a user's own loop over ``step`` a reverse-mode
    # gradient keeps the state and the body loads of each step, not all of the step's residuals
    return checkpointing.remat_step(functools.partial(_step_body, integrator=integrator))(
        aircraft, state, controls, dt, wind, atmosphere, gravity, dispersion)


def _step_body(aircraft, state, controls, dt, wind, atmosphere, gravity, dispersion, *, integrator):
    y = flatten_state(state)
    wind_t = _wind_tuple(wind)
    y_new, _ = advance(aircraft, y, controls, jnp.where(dt > 0.0, dt, 0.0), wind=wind_t, atmosphere=atmosphere,
                       integrator=integrator, gravity=gravity, dispersion=dispersion)
    inputs_ok = all_finite(controls) & all_finite(wind_t)
    return unflatten_state(*guard(y, status_of(state), y_new, dt, inputs_ok))


def step(aircraft: Aircraft, state: State, controls: Controls, dt, *, integrator: str = "euler",
         atmosphere=None, wind=None, gravity: float = STANDARD_GRAVITY, dispersion: Dispersion | None = None) -> State:
    """Advance one aircraft by one time step (guarded).

    Args:
      aircraft, state, controls: as for ``loads``; dispersion: optional per-lane ``Dispersion``.
      dt: () time step [s], > 0.
      integrator: "euler" (explicit, the seed's), "semi_implicit" or "rk4".
      atmosphere: ``ISA()`` (default) or ``ConstantAtmosphere(density)``.
      wind: (3,) world-frame air velocity [m/s], held over the step.
      gravity: [m/s^2].
    Returns:
      the new ``State``, with ``status`` set (0 when all is well).
    Raises:
      ValueError: in eager calls, for dt <= 0 or a non-finite state.
    """
    integrators.get(integrator)
    validate_inputs(state, dt)
    atmosphere = ISA() if atmosphere is None else atmosphere
    wind = jnp.zeros(3) if wind is None else wind
    return _step_impl(aircraft, state, controls, dt, wind, atmosphere, gravity, dispersion, integrator)


def controller_for(controls, steps: int):
    """The controller ``rollout`` flies for its ``controls`` argument (constant, schedule or function)."""
    if callable(controls) and not isinstance(controls, Controls):
        return FunctionControls(controls)
    if not isinstance(controls, Controls):
        raise TypeError(f"controls must be a Controls or a function (t, state) -> Controls, got {type(controls).__name__}")
    ndims = {jnp.ndim(x) for x in jax.tree_util.tree_leaves(controls)}
    if ndims == {0}:
        return ConstantControls(controls)
    lengths = {jnp.shape(x)[0] for x in jax.tree_util.tree_leaves(controls) if jnp.ndim(x) >= 1}
    if ndims <= {0, 1} and lengths == {steps}:
        return ScheduledControls(controls)
    raise ValueError(f"Controls leaves must be scalars (held constant) or have a leading time axis of "
                     f"length steps={steps}; got shapes {[jnp.shape(x) for x in jax.tree_util.tree_leaves(controls)]}")


def environment_for(wind, steps: int):
    """The environment ``rollout`` flies for its ``wind`` argument (None, constant, schedule or function)."""
    if wind is None:
        return SteadyAir()
    if callable(wind):
        return FunctionAir(wind)
    shape = jnp.shape(wind)
    if shape == (3,):
        return SteadyAir(jnp.asarray(wind))
    if shape == (steps, 3):
        return ScheduledAir(jnp.asarray(wind))
    raise ValueError(f"wind must be (3,), (steps, 3) = ({steps}, 3) or a function (t, state) -> (3,); got shape {shape}")


@functools.partial(jax.jit, static_argnames=("steps", "record_every", "checkpoint"))
def _rollout_impl(flight: Flight, state: State, *, steps: int, record_every: int, checkpoint):
    carry, trajectory, _ = fly(flight, start(flight, state), steps, record_every=record_every,
                               record=lambda c: unflatten_state(c.y, c.status), checkpoint=checkpoint)
    return unflatten_state(carry.y, carry.status), trajectory


def rollout(aircraft: Aircraft, state: State, controls: ControlsLike, dt, steps: int, *, integrator: str = "euler",
            record_every: int = 1, atmosphere=None, wind: WindLike = None, gravity: float = STANDARD_GRAVITY,
            t0=0.0, dispersion: Dispersion | None = None, checkpoint="step", loads_kernel: str = "unrolled"):
    """Simulate ``steps`` steps of one aircraft with ``lax.scan``.

    Args:
      aircraft, state: as for ``step``; dispersion: optional per-lane ``Dispersion``.
      controls: a ``Controls`` held constant; a ``Controls`` whose leaves have
        a leading time axis of length ``steps``; or a function
        ``(t, state) -> Controls`` evaluated at the start of each step
        (t [s] from ``t0``).
      dt: () time step [s]; steps: number of steps (static).
      integrator: "euler", "semi_implicit" or "rk4".
      record_every: keep every k-th state (``steps`` must be a multiple of k).
      atmosphere: ``ISA()`` (default) or ``ConstantAtmosphere``.
      wind: None (calm), (3,) constant, (steps, 3) schedule, or a function
        ``(t, state) -> (3,)``; world-frame air velocity [m/s].
      gravity: [m/s^2]; t0: start time [s].
      checkpoint: what a reverse-mode gradient keeps of the forward pass
        (``jaxflight.core.checkpointing``, docs/gradients.md): "step" (the
        default: each step recomputed once in the backward pass, keeping the
        state and the six body loads per step), "none" (JAX's default, every
        residual of every step), "sqrt" (nested loops, ~2 sqrt(n) states),
        "recursive" (~2 log2(n) states, O(n log n) recomputation), or
        ``checkpointing.Nested(levels)``. Values and forward-mode derivatives
        do not depend on it.
      loads_kernel: "unrolled" (default: the fastest step) or "vectorised"
        (a smaller program, faster to compile: the fit's choice); see
        ``dynamics.derivative``.
    Returns:
      (final_state, trajectory): trajectory is a ``State`` whose leaves have a
      leading axis of length steps // record_every; entry k is the state at
      t0 + (k + 1) * record_every * dt.

    Health is checked at every recorded state: a lane whose state turns
    non-finite within an interval is frozen at its last recorded (finite)
    state and flagged ``STATUS_NONFINITE``; a lane given a non-finite state
    or a bad dt is not advanced and flagged. Neighbouring lanes are unaffected.
    """
    integrators.get(integrator)
    steps, record_every = int(steps), int(record_every)
    if steps < 1 or record_every < 1 or steps % record_every:
        raise ValueError(f"steps ({steps}) must be a positive multiple of record_every ({record_every})")
    validate_inputs(state, dt)
    controller = controller_for(controls, steps)
    if isinstance(controller, ScheduledControls):  # scalar leaves are held constant over the schedule
        controller = ScheduledControls(jax.tree_util.tree_map(
            lambda x: jnp.broadcast_to(x, (steps,)) if jnp.ndim(x) == 0 else x, controller.controls))
    flight = Flight(aircraft=aircraft, controller=controller, environment=environment_for(wind, steps),
                    dispersion=dispersion, atmosphere=ISA() if atmosphere is None else atmosphere, dt=dt, t0=t0,
                    gravity=gravity, integrator=integrator, loads_kernel=loads_kernel)
    checkpointing.resolve(checkpoint, steps // record_every)  # reject an unknown policy before tracing
    return _rollout_impl(flight, state, steps=steps, record_every=record_every, checkpoint=checkpoint)


__all__ = ["ControlsLike", "Loads", "WindLike", "controller_for", "environment_for", "loads", "rollout", "step",
           "validate_inputs"]
