"""brax 0.14.2 against JAX >= 0.10: the one missing name.

brax's PPO (``brax/training/agents/ppo/train.py`` and ``brax/training/pmap.py``)
calls ``jax.device_put_replicated``, which JAX 0.10.0 removed from its public
namespace (it raises ``AttributeError: jax.device_put_replicated is
deprecated``). The implementation is still in ``jax._src.api``; when the public
name is missing it is put back (only then, and only that name), so brax's
training runs unchanged. Everything else brax uses (``jax.pmap``, ...) works
on JAX 0.10.2 as it is.
"""

from __future__ import annotations

import jax


def ensure_brax_compatible() -> None:
    """Restore ``jax.device_put_replicated`` if this JAX removed it (idempotent)."""
    try:
        jax.device_put_replicated  # noqa: B018
        return
    except AttributeError:
        pass
    from jax._src.api import device_put_replicated

    jax.device_put_replicated = device_put_replicated
