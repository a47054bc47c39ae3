"""Per-compilation XLA options, where this XLA knows them, and a ``jit`` that applies them.

The solvers (trim, fit, the manoeuvre trims, recorded-flight replays) compile
large, differentiated programs that run briefly. XLA:CPU's newer loop fusion
emitters compiled them 2-4x slower for no gain in the run (JAX 0.10.2, 2-core
CPU: trim of 1024 points 6.5 s against 3.5 s), so their jits ask for the
classic emitters. The option is per compilation (nothing global changes). XLA
0.11 removed it (``No such compile option``), so it is probed once and dropped
where it is unknown: the same code then compiles with that XLA's defaults.
"""

from __future__ import annotations

import functools
import importlib.metadata
import os

import jax

_EMITTER_OPTION = "xla_cpu_use_fusion_emitters"
#: What the solvers' top-level jits ask for, where this XLA accepts it.
SOLVER_COMPILER_OPTIONS = {_EMITTER_OPTION: False}
_accepted_options = None

#: The same choice for every compilation of a process (notebooks, the test suite).
CLASSIC_EMITTERS_FLAG = f"--{_EMITTER_OPTION}=false"


def xla_has_classic_emitters() -> bool:
    """Whether the installed jaxlib still knows ``--xla_cpu_use_fusion_emitters`` (removed in 0.11).

    Read from the version, not probed: XLA aborts the process on a flag it does not know.
    """
    major, minor = (int(x) for x in importlib.metadata.version("jaxlib").split(".")[:2])
    return (major, minor) < (0, 11)


def configure_xla(*, vector_width: int | None = 512, host_devices: int | None = None,
                  classic_emitters: bool = False) -> str:
    """Set this process's XLA:CPU flags, each only where ``XLA_FLAGS`` names none of its kind.

    The one place jaxflight's XLA settings are made (the CLI, the benchmarks, the test suite
    and the notebooks call it). XLA reads ``XLA_FLAGS`` when JAX starts its first backend, so
    call it before any computation (importing jax or jaxflight is fine).

    Args:
      vector_width: ``--xla_cpu_prefer_vector_width`` [bits]: 512 measured about 1.35x on
        AVX-512 machines and harmless elsewhere; None leaves XLA's default.
      host_devices: split the CPU into this many XLA host devices (what ``jax.sharding``
        spreads a batch over; one per core measured 1.6x on the 2-core Xeon); None: one.
      classic_emitters: compile with XLA:CPU's classic loop emitters where this XLA has them
        (JAX < 0.11): large gradient and solver programs compile 2-3x faster on JAX 0.10.
    Returns:
      the resulting ``XLA_FLAGS``.
    """
    flags = os.environ.get("XLA_FLAGS", "")
    if vector_width is not None and "xla_cpu_prefer_vector_width" not in flags:
        flags += f" --xla_cpu_prefer_vector_width={int(vector_width)}"
    if host_devices is not None and "xla_force_host_platform_device_count" not in flags:
        flags += f" --xla_force_host_platform_device_count={max(int(host_devices), 1)}"
    if classic_emitters and _EMITTER_OPTION not in flags and xla_has_classic_emitters():
        flags += f" {CLASSIC_EMITTERS_FLAG}"
    os.environ["XLA_FLAGS"] = flags.strip()
    return os.environ["XLA_FLAGS"]


def compiler_options():
    """The subset of ``SOLVER_COMPILER_OPTIONS`` this XLA accepts (probed once, on first use), or None."""
    global _accepted_options
    if _accepted_options is None:
        try:
            jax.jit(lambda x: x + 1.0, compiler_options=SOLVER_COMPILER_OPTIONS).lower(1.0).compile()
            _accepted_options = dict(SOLVER_COMPILER_OPTIONS)
        except Exception:  # an unknown option, or a backend that rejects it
            _accepted_options = {}
    return _accepted_options or None


class lazy_jit:
    """``jax.jit`` created on first call; with ``compiler_options()`` when called at top level.

    JAX accepts compiler options only on a top-level jit, so calls with traced
    arguments (inside a user's ``jit``, ``grad``, ``vmap``) use a plain
    ``jax.jit`` of the same function. Creating the jits lazily keeps
    ``import jaxflight`` from initialising the backend.

    Use as ``lazy_jit(fun)``, ``@lazy_jit`` or ``@lazy_jit(static_argnames=...)``.
    """

    def __init__(self, fun=None, **jit_kwargs):
        self.fun, self.jit_kwargs, self._top, self._nested = fun, jit_kwargs, None, None
        if fun is not None:
            functools.update_wrapper(self, fun)

    def __call__(self, *args, **kwargs):
        if self.fun is None:  # used as @lazy_jit(static_argnames=...)
            return lazy_jit(args[0], **self.jit_kwargs)
        return self._pick(args, kwargs)(*args, **kwargs)

    def _pick(self, args, kwargs):
        traced = any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves((args, kwargs)))
        if traced:
            if self._nested is None:
                self._nested = jax.jit(self.fun, **self.jit_kwargs)
            return self._nested
        if self._top is None:
            self._top = jax.jit(self.fun, compiler_options=compiler_options(), **self.jit_kwargs)
        return self._top

    def lower(self, *args, **kwargs):
        return self._pick(args, kwargs).lower(*args, **kwargs)


def batch_bucket(n: int) -> int:
    """Batch size to compile for: 64 up to 64 points, else n rounded up to 2 significant bits (<= 25 % padding).

    Solvers that jit per batch size (trim, linearisation) pad to these sizes so
    that nearby sizes share one compiled program.
    """
    if n <= 64:
        return 64
    k = n.bit_length() - 3
    return -(-n // (1 << k)) * (1 << k)
