"""A controller run at a lower rate than the physics: zero-order hold of its controls.

``ZeroOrderHold(controller, every)`` is a ``Controller`` (``jaxflight.core.protocols``) that
runs ``controller`` at the global steps k with ``k % every == 0`` (t = k dt, the physics step
dt), with the controller's own step ``every * dt`` (a PID's integrators advance by that), and
holds its controls over the ``every`` physics steps that follow (zero-order hold: the controls
are piecewise constant, as a digital autopilot's are between two samples). ``every = 1`` is
not wrapped by the users (``jaxflight.montecarlo``): the controller then runs every step,
unchanged.

The update is a ``lax.cond`` on the (unbatched) step index, so a lane does the controller's
work only on update steps. Controls that the controller returns as Python numbers (the
autopilot's flap, a constant 0.0) stay constants of the program (XLA folds them into the
element loads): only the traced ones are held in the state.

The first update is the first step with ``k % every == 0``: a flight that starts at such a
step (the Monte Carlo engine starts every lane at k = 0) never flies with the held
placeholders of ``init`` (zeros).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from jaxflight.core.pytree import pytree_dataclass, static_field

_CALM = (0.0, 0.0, 0.0)


def _is_constant(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _split(controls):
    """(traced leaves, (treedef, leaves with None where traced)) of a controls pytree."""
    leaves, treedef = jax.tree_util.tree_flatten(controls)
    constants = tuple(x if _is_constant(x) else None for x in leaves)
    return [x for x in leaves if not _is_constant(x)], (treedef, constants)


def _join(traced, layout):
    treedef, constants = layout
    it = iter(traced)
    return jax.tree_util.tree_unflatten(treedef, [next(it) if c is None else c for c in constants])


@pytree_dataclass
class ZeroOrderHold:
    """``controller`` run every ``every`` physics steps, its controls held in between.

    Attributes:
      controller: any ``Controller`` (for example ``control.autopilot.Autopilot``).
      every: static int >= 1, physics steps per controller update (the control period is
        ``every * dt``).

    State: ``(controller state, held)``, ``held`` the traced leaves of the last controls.
    """

    controller: Any
    every: int = static_field(default=1)

    def _probe(self, cstate, k, t, y, wind, dt):
        # Tracing the controller once tells which of its outputs are Python constants; the
        # probe's arrays are unused, and XLA removes them (no work at run time).
        controls, _ = self.controller.step(cstate, k, t, y, wind, dt)
        return _split(controls)

    def init(self, y):
        inner = self.controller.init(y)
        traced, _ = self._probe(inner, jnp.int32(0), 0.0, y, _CALM, 1.0)
        return inner, tuple(jnp.zeros_like(x) for x in traced)

    def step(self, cstate, k, t, y, wind, dt):
        if self.every < 1 or int(self.every) != self.every:
            raise ValueError(f"ZeroOrderHold.every must be a whole number >= 1, got {self.every!r}")
        inner, held = cstate
        dt_control = dt * self.every
        _, layout = self._probe(inner, k, t, y, wind, dt_control)

        def update(_):
            controls, new_inner = self.controller.step(inner, k, t, y, wind, dt_control)
            traced, _ = _split(controls)
            return new_inner, tuple(jnp.asarray(x, h.dtype) for x, h in zip(traced, held))

        def keep(_):
            return inner, held

        inner, held = jax.lax.cond(k % self.every == 0, update, keep, None)
        return _join(held, layout), (inner, held)


__all__ = ["ZeroOrderHold"]
