"""Small math kernels on 3-vectors held as tuples of arrays (structure of arrays).

Keeping x, y, z as separate arrays means that, under ``jax.vmap``, every
operation is on a contiguous (N,) batch: XLA fuses the whole step into a few
elementwise loops instead of many small ops on (N, 3) slices.
"""

from __future__ import annotations

import math

import jax
import jax.extend
import jax.numpy as jnp
from jax import lax
from jax.interpreters import ad, batching, mlir

Vec = tuple  # (x, y, z), each an array of the same shape


def dot(a: Vec, b: Vec):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def add(a: Vec, b: Vec) -> Vec:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def scale(s, a: Vec) -> Vec:
    return (s * a[0], s * a[1], s * a[2])


def unstack(v) -> Vec:
    """(..., k) array -> tuple of its k components (...) (k = 3 for a vector).

    Written with ``lax.split`` (XLA slices, as indexing would be) because its
    transpose is a concatenate: the transpose of three indexings is a sum of
    three pads, which XLA:CPU fuses with the cotangents' producers into a loop
    that recomputes them for every output element (a reverse-mode step took
    26 ms instead of 0.35 ms at N = 256).
    """
    return unstack_axis(v, -1)


def unstack_axis(v, axis: int) -> tuple:
    """The slices of ``v`` along ``axis`` as a tuple (``lax.split``, transposed as a concatenate)."""
    v = jnp.asarray(v)
    axis = axis % v.ndim
    parts = lax.split(v, (1,) * v.shape[axis], axis=axis)
    return tuple(lax.squeeze(p, (axis,)) for p in parts)


def stack(v: Vec):
    """Tuple of three (...) arrays -> (..., 3) array."""
    return jnp.stack(jnp.broadcast_arrays(*v), axis=-1)


def quat_rotate(q, v: Vec) -> Vec:
    """Rotate body vector v to the world frame by unit quaternion q = (w, x, y, z), body -> world."""
    w, x, y, z = q
    # v' = v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z)
    t = scale(2.0, cross((x, y, z), v))
    return add(add(v, scale(w, t)), cross((x, y, z), t))


def quat_rotate_inverse(q, v: Vec) -> Vec:
    """Rotate world vector v into the body frame (the conjugate rotation)."""
    w, x, y, z = q
    return quat_rotate((w, -x, -y, -z), v)


def quat_times_vector(q, omega: Vec):
    """Quaternion product q * (0, omega), as a 4-tuple."""
    w, x, y, z = q
    p, r_, s = omega
    return (
        -x * p - y * r_ - z * s,
        w * p + y * s - z * r_,
        w * r_ + z * p - x * s,
        w * s + x * r_ - y * p,
    )


@jax.custom_jvp
def maximum(x, y):
    """``jnp.maximum`` (same values, NaN included) with the derivative of the larger argument.

    At a tie the derivative is the first argument's (a subgradient). JAX's own
    rule splits ties in half with a division, and XLA:CPU gives every divide a
    kernel of its own: in a backward pass, one per max, min or clip.
    """
    return jnp.maximum(x, y)


@maximum.defjvp
def _maximum_jvp(primals, tangents):
    x, y = primals
    return jnp.maximum(x, y), jnp.where(x >= y, tangents[0], tangents[1])


@jax.custom_jvp
def minimum(x, y):
    """``jnp.minimum`` with the derivative of the smaller argument (the first at a tie); see ``maximum``."""
    return jnp.minimum(x, y)


@minimum.defjvp
def _minimum_jvp(primals, tangents):
    x, y = primals
    return jnp.minimum(x, y), jnp.where(x <= y, tangents[0], tangents[1])


def clip(x, lo, hi):
    """``jnp.clip`` (min(max(x, lo), hi)) with derivative 1 on the closed interval [lo, hi], no division."""
    return minimum(maximum(x, lo), hi)


def safe_sqrt(x, tiny):
    """sqrt(x) for x >= 0 with a finite gradient at 0 (double-where): 0 for x <= tiny."""
    positive = x > tiny
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, x, 1.0)), 0.0)


# atan(a) = a * P(a^2) on [0, 1]: a minimax fit (Lawson iteration on 4001
# Chebyshev nodes), max abs error 3.7e-8 rad in float64 arithmetic, below float32's
# resolution of pi/4; tests/test_numpy_reference.py::test_fast_math_kernels checks the float32 error against NumPy.
_ATAN_COEFFS = (
    0.9999993355776593,
    -0.33329860775199927,
    0.19946565506043343,
    -0.13908628680222881,
    0.0964219482050033,
    -0.05591228935885088,
    0.02186293005277543,
    -0.004054559057438365,
)


# asin(t) = t * Q(t^2) on [0, sqrt(1/2)]: a minimax fit (Lawson iteration on 4001 Chebyshev
# nodes), max abs error 9.0e-10 rad in float64 arithmetic, 1.8 float32 ulp evaluated in float32.
_ASIN_COEFFS = (
    1.0000000236393307,
    0.1666639817950252,
    0.07508918033616625,
    0.04330519092203903,
    0.041125810128471746,
    -0.027334610825745627,
    0.15158248594271148,
    -0.18684494724883632,
    0.14806221762423374,
)


# asin(w) = w * sum_k a_k w^(2k), the Taylor series a_k = (2k)! / (4^k (k!)^2 (2k + 1)), 18 terms:
# for |w| <= sin(pi/8) the first omitted term is below 4e-18 relative (float64 needs 1.1e-16).
_ASIN_TAYLOR_F64 = tuple(math.comb(2 * k, k) / (4.0**k * (2 * k + 1)) for k in range(18))
_SIN_PI_8, _COS_PI_8 = math.sin(math.pi / 8), math.cos(math.pi / 8)


def _first_octant_angle_f64(t, big):
    """asin(t) for the unit vector (big, t), 0 <= t <= big, float64 [rad] in [0, pi/4].

    Above pi/8 the vector is rotated by -pi/8 (two products), which leaves an
    angle in [0, pi/8]: there the Taylor series of asin converges to float64
    accuracy in 18 terms. Below, asin(t) directly, so a zero angle stays exactly
    zero (the seed's fin table jumps there). No division, no libm call: XLA:CPU
    vectorises it.
    """
    rotate = t > _SIN_PI_8
    w = jnp.where(rotate, t * _COS_PI_8 - big * _SIN_PI_8, t)  # sin(angle - pi/8) or sin(angle)
    u = w * w
    p = _ASIN_TAYLOR_F64[-1]
    for k in reversed(_ASIN_TAYLOR_F64[:-1]):
        p = p * u + k
    return jnp.where(rotate, math.pi / 8, 0.0) + w * p


def _from_first_octant(r, swapped, x, y):
    """The angle in (-pi, pi] of (x, y) from r, the angle in [0, pi/4] of its first-octant reflection.

    ``swapped``: |y| > |x| (r was measured from the y axis).
    """
    r = jnp.where(swapped, 0.5 * math.pi - r, r)
    r = jnp.where(x < 0.0, math.pi - r, r)
    return jnp.where(y < 0.0, -r, r)


def unit_angle(sin_a, cos_a, y=None, x=None):
    """The angle in (-pi, pi] of the unit vector (cos_a, sin_a), without a division.

    The smaller of |sin_a|, |cos_a| is at most sqrt(1/2), where an odd
    polynomial gives asin to float32 accuracy (float64: a rotation by pi/8 and
    asin's Taylor series, ``_first_octant_angle_f64``); the octant is restored
    by reflections, as in ``fast_atan2``. Callers that normalise a vector anyway
    get its angle for the price of a polynomial (``fast_atan2`` needs a divide,
    which also makes XLA:CPU store its result in a separate kernel; XLA:CPU's
    own atan2 is a scalar libm call per lane, about half of a float64 step).

    The result is exact only for unit vectors: an input of length 1 + e is off
    by about e rad. ``y``, ``x`` (the unnormalised components) are accepted for
    callers that have them and are not used.

    Derivative: that of atan2 on the unit circle, cos_a d(sin_a) - sin_a d(cos_a)
    (a custom JVP), not the polynomial's: reverse mode then stores no Horner
    intermediates (one per term and element) and no octant masks.
    """
    del y, x
    return _unit_angle(sin_a, cos_a)


@jax.custom_jvp
def _unit_angle(sin_a, cos_a):
    s, c = jnp.abs(sin_a), jnp.abs(cos_a)
    t = jnp.minimum(s, c)
    if jnp.result_type(sin_a, cos_a) == jnp.float64:
        r = _first_octant_angle_f64(t, jnp.maximum(s, c))
    else:
        u = t * t
        p = _ASIN_COEFFS[-1]
        for k in reversed(_ASIN_COEFFS[:-1]):
            p = p * u + k
        r = t * p
    return _from_first_octant(r, s > c, cos_a, sin_a)


@_unit_angle.defjvp
def _unit_angle_jvp(primals, tangents):
    (sin_a, cos_a), (d_sin, d_cos) = primals, tangents
    return _unit_angle(sin_a, cos_a), cos_a * d_sin - sin_a * d_cos


def fast_atan2(y, x):
    """atan2(y, x) in (-pi, pi] by range reduction and a polynomial (elementwise, vectorisable).

    XLA:CPU calls scalar libm for atan2; this form vectorises. Float64 inputs
    use ``jnp.arctan2`` (reference accuracy). atan2(0, 0) = 0 with zero gradient.
    """
    if jnp.result_type(y, x) == jnp.float64:
        zero = (x == 0.0) & (y == 0.0)
        return jnp.where(zero, 0.0, jnp.arctan2(jnp.where(zero, 0.0, y), jnp.where(zero, 1.0, x)))
    ax, ay = jnp.abs(x), jnp.abs(y)
    big = jnp.maximum(ax, ay)
    small = jnp.minimum(ax, ay)
    safe_big = jnp.where(big > 0.0, big, 1.0)
    a = small / safe_big
    s = a * a
    p = _ATAN_COEFFS[-1]
    for c in reversed(_ATAN_COEFFS[:-1]):
        p = p * s + c
    return _from_first_octant(a * p, ay > ax, x, y)


def materialize(*values):
    """The identity on a few float arrays of one shape, computed together in one XLA kernel.

    Why: XLA:CPU has no multi-output fusion. A value used by several consumers
    is stored only if its last op is "expensive" (a divide, sqrt, exp, ...);
    otherwise each consumer's kernel recomputes it. The six sums of the element
    loads (force and moment) each pulled a full copy of all the per-element
    aerodynamics into their own kernel (6x the work), and in RK4 every stage
    compounded that (compiles of many minutes, gigabytes of memory).
    ``lax.optimization_barrier`` is dropped by XLA:CPU and a conditional with
    identical branches is simplified away, but a *variadic reduce* is one
    kernel with several outputs. Each value is broadcast over a new axis of
    size 2 and reduced with max (max(v, v) = v exactly, NaN and -0 included):
    XLA computes all of them in one vectorised loop, sharing their common
    subexpressions, and stores them. (Stacking with a zero and adding instead
    makes XLA emit a pad with a branch in the loop, which LLVM does not
    vectorise.) Unused outputs are removed by XLA as usual.

    One caveat of the broadcast: XLA will not fuse an "expensive" op into it,
    so sqrt/divide inside the computed values become kernels of their own
    (see ``rsqrt``, which avoids that for float32).

    Derivatives: it is a linear primitive, its own JVP and its own transpose.
    Tangents are materialised together like the values, and so are
    cotangents in reverse mode: the backward pass gets the same kernel
    boundaries as the forward one, and placing a ``materialize`` on the
    inputs of a computation makes the cotangents of those inputs one kernel
    (see docs/gradients.md). Symbolic-zero tangents stay zero.

    Arguments are broadcast to a common shape and floating dtype.
    """
    dtype = jnp.result_type(*values)
    if not jnp.issubdtype(dtype, jnp.floating):
        raise TypeError(f"materialize takes floating arrays, got {dtype}")
    shape = jnp.broadcast_shapes(*(jnp.shape(v) for v in values))
    return tuple(_materialize_p.bind(*(jnp.broadcast_to(jnp.asarray(v, dtype), shape) for v in values)))


def _materialize_impl(*values):
    lowest = jnp.array(-jnp.inf, values[0].dtype)
    pairs = tuple(jnp.broadcast_to(v, (2,) + v.shape) for v in values)
    return lax.reduce(pairs, (lowest,) * len(values),
                      lambda a, b: tuple(jnp.maximum(x, y) for x, y in zip(a, b)), (0,))


def _materialize_nonzero(values):
    """``materialize`` on the entries that are not symbolic zeros (those stay as they are)."""
    live = [i for i, v in enumerate(values) if type(v) is not ad.Zero]
    out = list(values)
    if live:
        for i, v in zip(live, _materialize_p.bind(*(values[i] for i in live))):
            out[i] = v
    return out


def _batch_last(args, dims):
    """The batched arguments with the batch axis last (unbatched ones broadcast)."""
    size = next(a.shape[d] for a, d in zip(args, dims) if d is not None)
    return [jnp.moveaxis(batching.bdim_at_front(a, d, size), 0, -1) for a, d in zip(args, dims)]


def _materialize_batch(args, dims):
    # The batch axis goes last: under ``vmap`` over aircraft of a per-element (E,) value the
    # result is stored (E, N), and the sums over the elements (``sum_along``) reduce its major
    # axis, a loop XLA:CPU vectorises over the aircraft.
    moved = _batch_last(args, dims)
    return _materialize_p.bind(*moved), (moved[0].ndim - 1,) * len(args)


_materialize_p = jax.extend.core.Primitive("jaxflight_materialize")
_materialize_p.multiple_results = True
_materialize_p.def_impl(_materialize_impl)
_materialize_p.def_abstract_eval(lambda *avals: list(avals))
mlir.register_lowering(_materialize_p, mlir.lower_fun(_materialize_impl, multiple_results=True))
ad.primitive_jvps[_materialize_p] = lambda primals, tangents: (_materialize_p.bind(*primals),
                                                               _materialize_nonzero(tangents))
ad.primitive_transposes[_materialize_p] = lambda cts, *args: _materialize_nonzero(cts)
batching.primitive_batchers[_materialize_p] = _materialize_batch


def sum_along(axis: int, *values):
    """Sums of several arrays of one shape along ``axis``, computed in one XLA kernel.

    A variadic reduction (one loop, one pass, every sum an output), for the
    same reason as ``materialize``: XLA:CPU gives each reduction its own
    kernel (about 1 us each at N = 256, and each recomputes its fused
    inputs); stacking and reducing once costs a copy. Linear: its JVP is
    itself, its transpose a broadcast. Arguments are broadcast to a common
    shape and floating dtype; returns a tuple.
    """
    dtype = jnp.result_type(*values)
    shape = jnp.broadcast_shapes(*(jnp.shape(v) for v in values))
    axis = axis % len(shape)
    return tuple(_sum_p.bind(*(jnp.broadcast_to(jnp.asarray(v, dtype), shape) for v in values), axis=axis))


def _sum_impl(*values, axis):
    # Unrolled adds of the slices along ``axis`` (in order), all outputs in one ``materialize``
    # kernel: vectorised over the other axes. (A variadic ``reduce`` with an add is one kernel
    # too, but XLA:CPU runs it element by element: 55 us instead of 5 for 48 sums over 8
    # elements at N = 256.)
    size = values[0].shape[axis]
    sums = []
    for v in values:
        total = lax.index_in_dim(v, 0, axis, keepdims=False)
        for i in range(1, size):
            total = total + lax.index_in_dim(v, i, axis, keepdims=False)
        sums.append(total)
    if not sums[0].ndim:
        return sums
    group = _SUMS_PER_KERNEL
    return [s for i in range(0, len(sums), group) for s in _materialize_impl(*sums[i:i + group])]


#: Sums per kernel in ``sum_along``: 48 in one kernel ran 4x slower than in groups of 12 (register
#: spills); 12 was fastest of 3, 6, 8, 12, 16, 24 (N = 256, float32, AVX-512).
_SUMS_PER_KERNEL = 12


def _sum_abstract(*avals, axis):
    shape = avals[0].shape[:axis] + avals[0].shape[axis + 1:]
    return [jax.core.ShapedArray(shape, a.dtype) for a in avals]


def _linear_jvp(primitive):
    """The JVP rule of a linear, elementwise-in-its-operands ``primitive`` (multiple results):
    the primitive itself on the operands whose tangent is not a symbolic zero, in one bind."""
    def jvp(primals, tangents, **params):
        live = [i for i, t in enumerate(tangents) if type(t) is not ad.Zero]
        out = primitive.bind(*primals, **params)
        t_out = [ad.Zero(jax.core.ShapedArray(o.shape, o.dtype)) for o in out]
        if live:
            for i, t in zip(live, primitive.bind(*(tangents[i] for i in live), **params)):
                t_out[i] = t
        return out, t_out
    return jvp


def _sum_transpose(cts, *args, axis):
    out = []
    for ct, x in zip(cts, args):
        aval = x.aval
        if type(ct) is ad.Zero:
            out.append(ad.Zero(aval))
        else:
            keep = tuple(d for d in range(len(aval.shape)) if d != axis)
            out.append(lax.broadcast_in_dim(ct, aval.shape, keep))
    return out  # a broadcast: XLA fuses it into its consumers


def _sum_batch(args, dims, *, axis):
    moved = _batch_last(args, dims)  # as for ``materialize``: batch axis minor, the sum along a major one
    return _sum_p.bind(*moved, axis=axis), (moved[0].ndim - 2,) * len(args)


_sum_p = jax.extend.core.Primitive("jaxflight_sum_along")
_sum_p.multiple_results = True
_sum_p.def_impl(_sum_impl)
_sum_p.def_abstract_eval(_sum_abstract)
mlir.register_lowering(_sum_p, mlir.lower_fun(_sum_impl, multiple_results=True))
ad.primitive_jvps[_sum_p] = _linear_jvp(_sum_p)
ad.primitive_transposes[_sum_p] = _sum_transpose
batching.primitive_batchers[_sum_p] = _sum_batch


def spread(size: int, *values):
    """Each value broadcast along a new leading axis of ``size`` (a tuple); the transpose of ``sum_along(0, ...)``.

    ``jnp.broadcast_to`` would do in forward mode; in reverse mode the
    transposes of separate broadcasts are separate reductions (a kernel
    each), while this one's transpose is one ``sum_along``.
    """
    dtype = jnp.result_type(*values)
    shape = jnp.broadcast_shapes(*(jnp.shape(v) for v in values))
    return tuple(_spread_p.bind(*(jnp.broadcast_to(jnp.asarray(v, dtype), shape) for v in values), size=size))


def _spread_impl(*values, size):
    return [jnp.broadcast_to(v, (size,) + v.shape) for v in values]


def _spread_transpose(cts, *args, size):
    live = [i for i, ct in enumerate(cts) if type(ct) is not ad.Zero]
    out = [ad.Zero(x.aval) for x in args]
    if live:
        for i, s in zip(live, _sum_p.bind(*(cts[i] for i in live), axis=0)):
            out[i] = s
    return out


def _spread_batch(args, dims, *, size):
    moved = _batch_last(args, dims)
    return _spread_p.bind(*moved, size=size), (moved[0].ndim,) * len(args)


_spread_p = jax.extend.core.Primitive("jaxflight_spread")
_spread_p.multiple_results = True
_spread_p.def_impl(_spread_impl)
_spread_p.def_abstract_eval(lambda *avals, size: [jax.core.ShapedArray((size,) + a.shape, a.dtype) for a in avals])
mlir.register_lowering(_spread_p, mlir.lower_fun(_spread_impl, multiple_results=True))
ad.primitive_jvps[_spread_p] = _linear_jvp(_spread_p)
ad.primitive_transposes[_spread_p] = _spread_transpose
batching.primitive_batchers[_spread_p] = _spread_batch


@jax.custom_jvp
def rsqrt(x):
    """1 / sqrt(x) for x > 0 (callers guard x <= 0 with the double-where).

    The bit-level initial guess (the exponent halved and negated by an integer
    subtraction from a magic constant, Lomont 2003; relative error < 3.5e-2)
    and Newton steps y <- y (1.5 - 0.5 x y^2), each squaring the error: three
    in float32 (max error 2.2 ulp over [1e-12, 1e12], tested), four in float64.
    Why not ``lax.rsqrt``: XLA:CPU counts sqrt and divide as "expensive" and
    will not fuse them into a ``materialize`` kernel, so each one became a
    separate pass over memory (24 per step); these multiply-adds fuse
    (float32 step 1.2x, float64 step 1.4x faster). Other dtypes use ``lax.rsqrt``.
    """
    dtype = jnp.result_type(x)
    if dtype == jnp.float32:
        itype, magic, steps = jnp.int32, 0x5F375A86, 3
    elif dtype == jnp.float64:
        itype, magic, steps = jnp.int64, 0x5FE6EB50C7B537A9, 4
    else:
        return lax.rsqrt(x)
    bits = lax.bitcast_convert_type(x, itype)
    y = lax.bitcast_convert_type(itype(magic) - lax.shift_right_logical(bits, itype(1)), dtype)
    for _ in range(steps):
        y = y * (1.5 - 0.5 * x * y * y)
    return y


@rsqrt.defjvp
def _rsqrt_jvp(primals, tangents):
    (x,), (t,) = primals, tangents
    y = rsqrt(x)
    return y, -0.5 * y * y * y * t
