"""The protocols of what a lane flies with: ``Controller``, ``Environment``, ``Monitor``.

A ``jaxflight.core.stepping.Flight`` holds one of each (the monitor is optional).
Each is a pytree (its leaves may be per lane under ``vmap``) written for ONE
aircraft, with a state the stepping layer carries in ``stepping.Carry``. In every
method ``k`` is the global step index (() int32), ``t`` the time of the step's
start [s], ``y`` the ``jaxflight.core.dynamics.Flat`` state at the start of the
step and ``dt`` the step [s]. The protocols are structural (``typing.Protocol``):
any class with these methods qualifies, nothing needs to subclass them.

Implementations: ``stepping.ConstantControls`` / ``ScheduledControls`` /
``FunctionControls``, ``control.autopilot.Autopilot``, ``montecarlo.engine.TimeSchedule``
(controllers); ``stepping.SteadyAir`` / ``ScheduledAir`` / ``FunctionAir``,
``environment.wind.WindField`` (environments); ``montecarlo.engine.EventMonitor`` (monitor).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import jax


@runtime_checkable
class Controller(Protocol):
    """Chooses the controls of each step."""

    def init(self, y) -> Any:
        """The controller's state at the start (a pytree; ``()`` when it has none)."""

    def step(self, cstate, k, t, y, wind, dt) -> tuple[Any, Any]:
        """``(Controls, cstate)`` for step ``k``.

        ``wind``: the world-frame air velocity 3-tuple of this step [m/s] (what a pitot sees).
        """


@runtime_checkable
class Environment(Protocol):
    """The air the aircraft flies through."""

    def init(self, y) -> Any:
        """The environment's state at the start (a pytree; ``()`` when it has none)."""

    def step(self, estate, k, t, y, dt) -> tuple[tuple, Any]:
        """``(wind, estate)``: the world-frame air velocity 3-tuple [m/s] held over step ``k``."""


@runtime_checkable
class Monitor(Protocol):
    """Watches each step (events, diagnostics) and may hold a lane."""

    def init(self, y) -> Any:
        """The monitor's state at the start."""

    def step(self, mstate, k, y, y_next, controls, wind, diagnostics) -> tuple[Any, jax.Array]:
        """``(mstate, hold)`` after step ``k``: ``hold`` () bool keeps the lane at ``y`` (a stopped lane).

        ``diagnostics``: the ``jaxflight.core.dynamics.Diagnostics`` of the loads at ``y``.
        """

    def on_guard(self, mstate, newly_bad, k_start) -> Any:
        """The state after a record's guard; ``newly_bad`` () bool: the record (begun at ``k_start``) turned non-finite.

        Optional: the stepping layer calls it only where a monitor defines it.
        """


__all__ = ["Controller", "Environment", "Monitor"]
