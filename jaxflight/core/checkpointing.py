"""Checkpointing for time loops: what a reverse-mode gradient keeps of the forward pass, by choice.

Reverse mode through a ``lax.scan`` of n steps needs, for every step, what
the step's derivative reads of its forward computation (its *residuals*).
Keeping all of them is JAX's default; for this simulator that is about a
thousand numbers per step and lane, written in the forward pass and read
back in the backward one. ``scan`` here is ``lax.scan`` with a policy that
trades that memory for recomputation:

=====================  ==============================================  ==========================
``checkpoint=``        kept per lane (n steps)                         forward evaluations
=====================  ==============================================  ==========================
``"none"``             every residual of every step (JAX's default)    1
``"step"`` (default)   each step's input carry and its body loads       2 (each step once more,
                       (the six numbers named ``LOADS_NAME``)          in the backward pass)
``Nested(levels=L)``   ~ L n^(1/L) carries (a segment boundary each)   L + 1
``"sqrt"``             ``Nested(2)``: ~ 2 sqrt(n) carries              3
``"recursive"``        ``Nested(ceil(log2 n))``: ~ 2 log2(n) carries   log2(n) + 1
=====================  ==============================================  ==========================

``Nested(L)`` splits the n steps into segments of k = ceil(n^(1/L)) steps,
recursively: each level is a ``lax.scan`` over segments whose body is a
``jax.checkpoint`` of the level below; the backward pass re-runs a segment
forward from its saved first carry, then runs that segment's backward
pass, with the innermost level checkpointed per step as for ``"step"``.
``"recursive"`` is this with halving at every level (k = 2): memory
logarithmic in n, forward work O(n log n), the trade diffrax's
``RecursiveCheckpointAdjoint`` makes (diffrax uses the online treeverse
algorithm, which spends fewer recomputations for the same memory).

Forward evaluation (no gradient) and forward-mode derivatives (``jvp``,
``jacfwd``) are unaffected by the policy: ``jax.checkpoint`` changes only
what reverse mode saves.

Measured (docs/gradients.md, 1000 Euler steps): ``"sqrt"`` and ``"recursive"``
keep 6 and 4 kB per aircraft against ``"step"``'s 59 kB, at 6x and 20x its
time on XLA:CPU.

Why ``"step"`` is the default: on XLA:CPU the saved residuals cost more to
write and read back than the step costs to recompute (measured in
docs/gradients.md), so per-step recomputation is both the smaller and the
faster choice. Saving the body loads keeps the backward pass from running
the element loads' unrolled forward kernel a second time (the derivative
rule of ``jaxflight.core.element_rule.summed_element_loads`` computes its own).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp

from jaxflight.core.aero import LOADS_NAME

POLICY_NAMES = ("none", "step", "sqrt", "recursive")


@dataclasses.dataclass(frozen=True)
class Nested:
    """Nested checkpointed scans: ``levels`` levels of segments of about n^(1/levels) steps.

    Attributes:
      levels: number of nesting levels, >= 1 (1 is ``"step"``).
      segment: optional fixed segment length k >= 2 at every level (the levels
        then cover k^levels steps; more steps run as several outer segments).
    """

    levels: int = 2
    segment: int | None = None

    def __post_init__(self):
        if int(self.levels) < 1:
            raise ValueError(f"Nested(levels={self.levels}): levels must be >= 1")
        if self.segment is not None and int(self.segment) < 2:
            raise ValueError(f"Nested(segment={self.segment}): a segment must have >= 2 steps")


def resolve(checkpoint, length: int):
    """The policy ``checkpoint`` (a name, a ``Nested`` or None) for a loop of ``length`` steps.

    Returns "none", "step" or a ``Nested``. Raises ``ValueError`` for an unknown policy
    (the message lists the valid ones).
    """
    if checkpoint is None or checkpoint == "none":
        return "none"
    if checkpoint == "step":
        return "step"
    if checkpoint == "sqrt":
        return Nested(2)
    if checkpoint == "recursive":
        return Nested(max(1, math.ceil(math.log2(max(length, 2)))), segment=2)
    if isinstance(checkpoint, Nested):
        return "step" if checkpoint.levels == 1 else checkpoint
    raise ValueError(f"checkpoint={checkpoint!r}: use one of {', '.join(repr(p) for p in POLICY_NAMES)}, "
                     "None, or jaxflight.core.checkpointing.Nested(levels=...)")


def remat_step(f):
    """``f`` wrapped in ``jax.checkpoint``: the backward pass recomputes it, keeping its inputs and the body loads.

    ``prevent_cse=False``: inside a scan (the only place this is used) JAX's
    CSE protection is not needed, and with it XLA could not hoist the
    loop-invariant work on the aircraft's constants out of the backward loop
    (measured: about a hundred extra small kernels per step).
    """
    return jax.checkpoint(f, prevent_cse=False, policy=jax.checkpoint_policies.save_only_these_names(LOADS_NAME))


def scan(f, init, xs=None, length: int | None = None, *, checkpoint="step"):
    """``lax.scan(f, init, xs, length)`` whose reverse-mode derivative follows ``checkpoint``.

    Args:
      f: ``(carry, x) -> (carry, y)``, as for ``lax.scan``.
      init: the initial carry; xs: per-step inputs with leading axis n (or None).
      length: n, required when ``xs`` is None.
      checkpoint: "step" (default), "none", "sqrt", "recursive", None (= "none")
        or ``Nested(levels, segment)``; see the module doc.
    Returns:
      (final carry, ys stacked over the n steps), as ``lax.scan``.
    """
    n = _length(xs, length)
    policy = resolve(checkpoint, n)
    if policy == "none":
        return jax.lax.scan(f, init, xs, length=n)
    if policy == "step":
        return jax.lax.scan(remat_step(f), init, xs, length=n)
    return _nested(f, init, xs, n, policy.levels, policy.segment)


def _length(xs, length):
    leaves = jax.tree_util.tree_leaves(xs)
    if leaves:
        n = int(jnp.shape(leaves[0])[0])
        if length is not None and int(length) != n:
            raise ValueError(f"length={length} does not match the leading axis {n} of xs")
        return n
    if length is None:
        raise ValueError("scan: give xs or length")
    return int(length)


def level_sizes(n: int, levels: int, segment: int | None = None) -> tuple:
    """Loop lengths (outermost first) of a ``Nested(levels, segment)`` loop over ``n`` steps.

    Inner levels run k steps each (``segment``, or ceil(n^(1/levels))); the
    outermost runs ceil(n / k^(levels - 1)). The product is at least n; the
    padding steps (fewer than k^(levels - 1)) are skipped, not computed.
    """
    if levels <= 1 or n <= 2:
        return (n,)
    k = int(segment) if segment else max(2, math.ceil(n ** (1.0 / levels) - 1e-9))
    inner = k ** (levels - 1)
    while levels > 1 and inner >= n:  # fewer levels when k^(levels-1) alone covers n
        levels -= 1
        inner = k ** (levels - 1)
    return (math.ceil(n / inner),) + (k,) * (levels - 1)


def _nested(f, init, xs, n: int, levels: int, segment: int | None):
    """Nested scans over ``level_sizes(n, ...)``, each level a ``jax.checkpoint`` of the one below.

    The padded steps beyond n run a ``lax.cond`` branch that returns the carry
    unchanged (its predicate depends on the step index only, so it stays a
    scalar branch under ``vmap``): one copy of ``f`` in the program at any depth.
    """
    sizes = level_sizes(n, levels, segment)
    total = math.prod(sizes)
    if len(sizes) == 1:  # saving no names here either: ``f`` may hold nested loops of its own
        return jax.lax.scan(jax.checkpoint(f, prevent_cse=False), init, xs, length=n)
    x0 = jax.tree_util.tree_map(lambda x: x[0], xs)
    _, y_shape = jax.eval_shape(f, init, x0)
    pad = lambda x: jnp.concatenate([x, jnp.zeros((total - n,) + x.shape[1:], x.dtype)]) if total > n else x
    padded = (jax.tree_util.tree_map(pad, xs), jnp.arange(total) < n)

    def guarded(carry, x_valid):
        x, valid = x_valid
        skip = lambda c, _: (c, jax.tree_util.tree_map(lambda s: jnp.zeros(s.shape, s.dtype), y_shape))
        return jax.lax.cond(valid, f, skip, carry, x)

    # The innermost level saves nothing but its input: a name the per-step policy would save (the
    # body loads) becomes a residual of every enclosing level too (JAX's partial evaluation applies
    # the inner policy), so the outermost loop would keep it for every step: memory linear in n.
    body = jax.checkpoint(guarded, prevent_cse=False)
    for size in reversed(sizes[1:]):
        body = jax.checkpoint(functools.partial(jax.lax.scan, body, length=size), prevent_cse=False)
        body = _as_scan_body(body)
    blocked = jax.tree_util.tree_map(lambda x: x.reshape(sizes + x.shape[1:]), padded)
    carry, ys = jax.lax.scan(body, init, blocked, length=sizes[0])
    ys = jax.tree_util.tree_map(lambda y: y.reshape((total,) + y.shape[len(sizes):])[:n], ys)
    return carry, ys


def _as_scan_body(scan_fn):
    """``(carry, xs) -> (carry, ys)`` from ``functools.partial(lax.scan, body)`` (its arguments in scan order)."""
    return lambda carry, xs: scan_fn(carry, xs)


__all__ = ["Nested", "POLICY_NAMES", "level_sizes", "remat_step", "resolve", "scan"]
