"""The one stepping layer every feature flies with, and the public ``loads``, ``step``, ``rollout``.

Three levels, each written for ONE aircraft (batch with ``jax.vmap``):

* ``advance(aircraft, y, controls, dt, ...) -> (y_next, Diagnostics)``: one
  integrator step on a ``Flat`` state, returning the loads diagnostics of the
  integrator's first evaluation (the state at the start of the step; RK4
  included) at no extra cost. Unguarded.
* ``Flight`` + ``fly_steps`` / ``fly``: a ``Flight`` bundles an aircraft (and
  its per-lane ``Dispersion``), a controller, an environment and optionally
  a monitor, each a pytree with the small protocol below; ``fly_steps`` runs
  ``n`` steps (a ``lax.scan``), ``fly`` runs records of ``record_every`` steps
  with the per-lane ``guard`` after each record and an optional recording
  function. ``rollout``, the autopilot, the Monte Carlo engine, the Brax
  environments and the identification records are thin users of these.
* ``guard``: a lane whose state turned non-finite over a record is frozen at
  its state at the start of the record and flagged; neighbours are untouched.

Protocols (duck-typed pytrees; ``k`` is the global step index, ``t`` [s]):

* controller: ``init(y) -> cstate``; ``step(cstate, k, t, y, wind, dt) ->
  (Controls, cstate)`` (``wind``: the world air velocity 3-tuple of this step,
  what a pitot sees);
* environment: ``init(y) -> estate``; ``step(estate, k, t, y, dt) ->
  (wind 3-tuple [m/s, world], estate)``;
* monitor (optional): ``init(y) -> mstate``; ``step(mstate, k, y, y_next,
  controls, wind, diagnostics) -> (mstate, hold)``: ``hold`` () bool keeps
  the lane at ``y`` (a stopped lane); ``on_guard(mstate, newly_bad, k_start)
  -> mstate`` after each record's guard.

Eager calls of ``step`` and ``rollout`` validate their inputs and raise clear
errors; inside ``jit``/``vmap`` problems become per-lane ``State.status`` bits.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxflight.core import checkpointing, integrators
from jaxflight.core import vecmath as m
from jaxflight.core.aircraft import Aircraft
from jaxflight.core.dispersion import Dispersion, dispersed_mass_properties
from jaxflight.core.dynamics import Diagnostics, Flat, derivative, flatten_state, unflatten_state
from jaxflight.core.pytree import pytree_dataclass, static_field
from jaxflight.core.state import STATUS_INVALID_DT, STATUS_NONFINITE, STATUS_NONFINITE_INPUT, Controls, State
from jaxflight.core.atmosphere import ISA, STANDARD_GRAVITY

ControlsLike = Controls | Callable[[jax.Array, State], Controls]
WindLike = jax.Array | Callable[[jax.Array, State], jax.Array] | None
CALM = (0.0, 0.0, 0.0)


# ---------------------------------------------------------------------------------------------- one step


def advance(aircraft: Aircraft, y: Flat, controls: Controls, dt, *, wind: m.Vec = CALM, atmosphere=None,
            integrator: str = "euler", gravity: float = STANDARD_GRAVITY,
            dispersion: Dispersion | None = None, loads_kernel: str = "unrolled") -> tuple[Flat, Diagnostics]:
    """One unguarded integrator step of one aircraft.

    Args:
      aircraft: the nominal aircraft; dispersion: this lane's ``Dispersion`` or None.
      y: ``Flat`` state (``flatten_state``).
      controls: held over the step.
      dt: () [s].
      wind: world-frame air velocity 3-tuple [m/s], held over the step.
      atmosphere: ``ISA()`` (default) or ``ConstantAtmosphere``.
      integrator: "euler", "semi_implicit" or "rk4".
      gravity: [m/s^2] along world -z.
      loads_kernel: "unrolled" (default, the fastest step) or "vectorised"
        (faster to compile: the fit uses it); see ``dynamics.derivative``.
    Returns:
      (y_next, diagnostics): the diagnostics of the loads at ``y`` (the
      integrator's first evaluation).
    """
    atmosphere = ISA() if atmosphere is None else atmosphere
    rate = functools.partial(_rate, aircraft, controls, atmosphere, wind, gravity, dispersion, loads_kernel)
    return integrators.get(integrator)(rate, y, dt)


def _rate(aircraft, controls, atmosphere, wind, gravity, dispersion, loads_kernel, y):
    return derivative(aircraft, y, controls, atmosphere, wind, gravity, dispersion, loads_kernel=loads_kernel)


def all_finite(tree) -> jax.Array:
    """() bool: every floating leaf of ``tree`` is finite (per lane under vmap)."""
    leaves = [jnp.all(jnp.isfinite(x)) for x in jax.tree_util.tree_leaves(tree)
              if jnp.issubdtype(jnp.result_type(x), jnp.inexact)]
    return functools.reduce(jnp.logical_and, leaves, jnp.asarray(True))


def guard(old, status, new, dt, inputs_ok=True):
    """Keep ``new`` where it is finite and the lane healthy, else freeze at ``old`` and flag.

    Args:
      old, new: pytrees of one lane (the state at the start and at the end of
        an interval, and whatever evolves with it: controller, environment).
      status: () int32 status bits of the lane (``STATUS_*``).
      dt: () the step [s] (a bad dt flags ``STATUS_INVALID_DT``).
      inputs_ok: () bool, the interval's inputs (controls, wind) were finite.
    Returns:
      (kept, status): ``new`` or ``old`` per lane, and the updated bits.

    Checking once per guarded interval (not inside the fused step) matters for
    speed: a finiteness test over all outputs makes every output depend on
    every other, and XLA:CPU then duplicates the whole step into each of them.
    """
    dt_ok = jnp.isfinite(dt) & (dt > 0.0)
    old_ok = all_finite(old) & inputs_ok
    new_ok = all_finite(new)
    # The three tests read every float of the carry: computed once per lane in one kernel
    # (``vecmath.materialize``), not again inside each select below (that cost more than a step).
    float_leaves = [x for x in jax.tree_util.tree_leaves(new) if jnp.issubdtype(jnp.result_type(x), jnp.floating)]
    dtype = jnp.result_type(*float_leaves) if float_leaves else jnp.float32
    dt_ok, old_ok, new_ok = (x > 0.5 for x in m.materialize(*(jnp.asarray(b, dtype) for b in (dt_ok, old_ok, new_ok))))
    advance_ok = dt_ok & old_ok & new_ok & (status == 0)
    kept = jax.tree_util.tree_map(lambda a, b: jnp.where(advance_ok, a, b), new, old)
    flags = (jnp.where(dt_ok, 0, STATUS_INVALID_DT) | jnp.where(old_ok, 0, STATUS_NONFINITE_INPUT)
             | jnp.where(new_ok | ~old_ok | ~dt_ok, 0, STATUS_NONFINITE))
    return kept, status | flags.astype(jnp.int32)


def status_of(state: State) -> jax.Array:
    """The state's status bits, zeros when it has none yet (int32, shape of the batch)."""
    if state.status is None:
        return jnp.zeros(jnp.shape(state.position)[:-1], jnp.int32)
    return jnp.asarray(state.status, jnp.int32)


# ---------------------------------------------------------------------------------------------- protocols


@pytree_dataclass
class ConstantControls:
    """Controller: the same ``Controls`` at every step."""

    controls: Controls

    def init(self, y):
        return ()

    def step(self, cstate, k, t, y, wind, dt):
        return self.controls, cstate


@pytree_dataclass
class ScheduledControls:
    """Controller: ``Controls`` whose leaves have a leading time axis, entry k at global step k."""

    controls: Controls

    def init(self, y):
        return ()

    def step(self, cstate, k, t, y, wind, dt):
        pick = lambda x: jax.lax.dynamic_index_in_dim(x, k, keepdims=False) if jnp.ndim(x) >= 1 else x
        return jax.tree_util.tree_map(pick, self.controls), cstate


@pytree_dataclass
class FunctionControls:
    """Controller: ``fn(t, state) -> Controls`` at the start of each step (``fn`` static)."""

    fn: Callable = static_field()

    def init(self, y):
        return ()

    def step(self, cstate, k, t, y, wind, dt):
        return self.fn(t, unflatten_state(y, None)), cstate


@pytree_dataclass
class SteadyAir:
    """Environment: a constant world-frame air velocity ``wind`` (3,) [m/s] (zeros: calm)."""

    wind: jax.Array = CALM

    def init(self, y):
        return ()

    def step(self, estate, k, t, y, dt):
        w = self.wind
        return (tuple(w) if isinstance(w, tuple) else m.unstack(jnp.asarray(w))), estate


@pytree_dataclass
class ScheduledAir:
    """Environment: world air velocity (steps, 3) [m/s], row k at global step k."""

    wind: jax.Array

    def init(self, y):
        return ()

    def step(self, estate, k, t, y, dt):
        return m.unstack(jax.lax.dynamic_index_in_dim(self.wind, k, keepdims=False)), estate


@pytree_dataclass
class FunctionAir:
    """Environment: ``fn(t, state) -> (3,)`` world air velocity [m/s] (``fn`` static)."""

    fn: Callable = static_field()

    def init(self, y):
        return ()

    def step(self, estate, k, t, y, dt):
        return m.unstack(jnp.asarray(self.fn(t, unflatten_state(y, None)))), estate


# ---------------------------------------------------------------------------------------------- the loop


@pytree_dataclass
class Flight:
    """Everything one lane flies with (a pytree: leaves may be per lane under ``vmap``).

    Attributes:
      aircraft: the nominal ``Aircraft``; dispersion: this lane's ``Dispersion`` or None.
      controller, environment, monitor: objects of the module doc's protocols (monitor may be None).
      atmosphere: ``ISA()`` or ``ConstantAtmosphere``.
      dt: () step [s]; t0: () time of global step 0 [s]; gravity: [m/s^2].
      integrator: "euler", "semi_implicit" or "rk4" (static).
      loads_kernel: "unrolled" or "vectorised" (static; ``advance``).
    """

    aircraft: Aircraft
    controller: Any
    environment: Any = SteadyAir()
    dispersion: Dispersion | None = None
    monitor: Any = None
    atmosphere: Any = ISA()
    dt: Any = 0.01
    t0: Any = 0.0
    gravity: float = static_field(default=STANDARD_GRAVITY)
    integrator: str = static_field(default="euler")
    loads_kernel: str = static_field(default="unrolled")


class Carry(NamedTuple):
    """What evolves in one lane: the state, its status bits and the protocol objects' states."""

    y: Flat
    status: jax.Array
    controller: Any
    environment: Any
    monitor: Any


class StepOutput(NamedTuple):
    """What one step of ``fly_steps`` saw (kept only when asked for)."""

    controls: Controls
    wind: tuple
    diagnostics: Diagnostics


def start(flight: Flight, state: State) -> Carry:
    """The initial ``Carry`` of a lane from its ``State``."""
    y = flatten_state(state)
    monitor = () if flight.monitor is None else flight.monitor.init(y)
    return Carry(y, status_of(state), flight.controller.init(y), flight.environment.init(y), monitor)


def one_step(flight: Flight, carry: Carry, k) -> tuple[Carry, StepOutput]:
    """One unguarded step ``k`` (global step index) of a lane."""
    y = carry.y
    t = flight.t0 + k * flight.dt
    wind, estate = flight.environment.step(carry.environment, k, t, y, flight.dt)
    # The wind (turbulence included) and the controls are read by every element's loads and by
    # the carried environment / controller states: each group is stored once, in one kernel,
    # so that XLA:CPU does not recompute the turbulence and the controller inside each consumer.
    wind, estate = _stored((tuple(wind), estate))
    controls, cstate = _stored(flight.controller.step(carry.controller, k, t, y, wind, flight.dt))
    y_next, diag = advance(flight.aircraft, y, controls, flight.dt, wind=wind, atmosphere=flight.atmosphere,
                           integrator=flight.integrator, gravity=flight.gravity, dispersion=flight.dispersion,
                           loads_kernel=flight.loads_kernel)
    mstate = carry.monitor
    if flight.monitor is not None:
        mstate, hold = flight.monitor.step(mstate, k, y, y_next, controls, wind, diag)
        y_next = jax.tree_util.tree_map(lambda a, b: jnp.where(hold, a, b), y, y_next)
    return Carry(y_next, carry.status, cstate, estate, mstate), StepOutput(controls, wind, diag)


def _stored(tree):
    """``tree`` with its floating leaves computed together in one XLA kernel (``vecmath.materialize``)."""
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    floats = [i for i, x in enumerate(leaves) if jnp.issubdtype(jnp.result_type(x), jnp.floating)]
    if floats:
        for i, v in zip(floats, m.materialize(*(leaves[i] for i in floats))):
            leaves[i] = v
    return jax.tree_util.tree_unflatten(treedef, leaves)


def fly_steps(flight: Flight, carry: Carry, k0, n: int, *, keep: Callable | None = None, checkpoint="step"):
    """``n`` unguarded steps from global step ``k0`` (a ``lax.scan``).

    Args:
      keep: optional ``(carry_after, StepOutput) -> pytree`` saved at every step.
      checkpoint: what reverse mode keeps of the forward pass
        (``jaxflight.core.checkpointing``): "step" (default), "none", "sqrt",
        "recursive", None or ``Nested``; no effect on values or forward mode.
    Returns:
      (carry, kept): kept has a leading axis n (None without ``keep``).
    """
    def body(c, j):
        c, out = one_step(flight, c, k0 + j)
        return c, (None if keep is None else keep(c, out))

    return checkpointing.scan(body, carry, jnp.arange(n, dtype=jnp.int32), checkpoint=checkpoint)


def guard_carry(flight: Flight, old: Carry, new: Carry, k_start, inputs_ok=True) -> Carry:
    """``guard`` applied to a whole lane carry after a record that began at global step ``k_start``."""
    floats = (new.y, new.controller, new.environment, new.monitor)
    (y, cstate, estate, mstate), status = guard((old.y, old.controller, old.environment, old.monitor),
                                                old.status, floats, flight.dt, inputs_ok)
    if flight.monitor is not None and hasattr(flight.monitor, "on_guard"):
        newly_bad = (status & STATUS_NONFINITE) != (old.status & STATUS_NONFINITE)
        mstate = flight.monitor.on_guard(mstate, newly_bad, k_start)
    return Carry(y, status, cstate, estate, mstate)


def fly(flight: Flight, carry: Carry, steps: int, *, record_every: int = 1, record: Callable | None = None,
        keep: Callable | None = None, k0=0, checkpoint="step"):
    """``steps`` steps in records of ``record_every``, guarded after each record.

    Args:
      record: optional ``(carry) -> pytree`` taken after each record's guard.
      keep: optional per-step ``(carry_after, StepOutput) -> pytree`` (see ``fly_steps``).
      k0: global index of the first step.
      checkpoint: the reverse-mode policy (``jaxflight.core.checkpointing``):
        steps are recomputed one by one unless it is "none"; a ``Nested`` /
        "sqrt" / "recursive" policy nests the loop over the records and,
        inside each record, the loop over its steps.
    Returns:
      (carry, records, kept): records with a leading axis steps // record_every
      (None without ``record``); kept (records, record_every, ...) or None.
    """
    if steps < 1 or record_every < 1 or steps % record_every:
        raise ValueError(f"steps ({steps}) must be a positive multiple of record_every ({record_every})")

    n_records = steps // record_every
    policy = checkpointing.resolve(checkpoint, n_records)
    nested = isinstance(policy, checkpointing.Nested)
    # a nested policy nests both loops: over the records, and over the steps inside each record
    # (with few records, say one record of all the steps, the outer nesting alone would keep
    # every step's state)
    inner = "none" if policy == "none" else (checkpoint if nested else "step")

    def one_record(c, r):
        k_start = k0 + r * record_every
        new, kept = fly_steps(flight, c, k_start, record_every, keep=keep, checkpoint=inner)
        new = guard_carry(flight, c, new, k_start)
        return new, (None if record is None else record(new), kept)

    # the records' loop: plain (each record's steps are checkpointed one by one), or nested
    # (a one-level "nesting" of the records, e.g. "recursive" over one record, would checkpoint
    # the whole record per step's policy and keep every step's body loads: leave that loop plain)
    outer = policy if nested and policy.levels > 1 else "none"
    carry, (records, kept) = checkpointing.scan(one_record, carry, jnp.arange(n_records, dtype=jnp.int32),
                                                checkpoint=outer)
    return carry, records, kept


# ---------------------------------------------------------------------------------------------- public API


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


__all__ = [
    "CALM", "Carry", "ConstantControls", "Flight", "FunctionAir", "FunctionControls", "Loads", "ScheduledAir",
    "ScheduledControls", "SteadyAir", "StepOutput", "advance", "all_finite", "controller_for", "environment_for",
    "fly", "fly_steps", "guard", "guard_carry", "loads", "one_step", "rollout", "start", "status_of", "step",
    "validate_inputs",
]
