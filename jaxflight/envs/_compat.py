"""brax 0.14.2 against JAX >= 0.10: the one missing name, restored only while brax trains.

brax's PPO (``brax/training/agents/ppo/train.py`` and ``brax/training/pmap.py``)
calls ``jax.device_put_replicated``, which JAX 0.10.0 removed from its public
namespace (it raises ``AttributeError: jax.device_put_replicated is
deprecated``). The implementation is still in ``jax._src.api``.
``brax_compatible()`` puts the public name back for the duration of a ``with``
block (``training.train`` wraps ``ppo.train`` in it) and removes it again
afterwards, so importing ``jaxflight.envs`` changes nothing in ``jax`` and
nothing outside the training call sees the name. Everything else brax uses
(``jax.pmap``, ...) works on JAX 0.10.2 as it is.
"""

from __future__ import annotations

import contextlib

import jax


def _missing() -> bool:
    try:
        jax.device_put_replicated  # noqa: B018
    except AttributeError:
        return True
    return False


@contextlib.contextmanager
def brax_compatible():
    """Within the block, ``jax.device_put_replicated`` exists (restored only if this JAX removed it)."""
    if not _missing():
        yield
        return
    from jax._src.api import device_put_replicated

    jax.device_put_replicated = device_put_replicated
    try:
        yield
    finally:
        del jax.device_put_replicated
