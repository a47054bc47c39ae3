"""Lift and drag coefficient tables and their evaluation.

A table gives C_L and C_D against angle of attack (degrees, as in the data)
for three deflection states of the element's trailing-edge flap: neutral
(deflection 0), down (+1) and up (-1). Deflection is continuous: between 0
and +-1 the coefficients are linear blends of the neutral and the down/up
tables, so controls are differentiable.

Evaluation is piecewise linear through the breakpoints, written as

    C(x) = v_0 + sum_k s_k * max(x - x_k, 0)

(``s_k`` the change of slope at breakpoint ``x_k``). That form is exact at
every breakpoint, purely elementwise (no search, no gather), and therefore
fuses into a single XLA kernel with the rest of the step.

Outside the table's angle range the coefficients blend continuously, over
``blend_deg`` degrees (smoothstep weight), from the table's end value to a
flat-plate model valid to +-180 deg (reverse flow included):

    C_L = cd90 * sin(a) * cos(a),   C_D = cd0_plate + cd90 * sin(a)^2

with ``cd90`` the plate's drag normal to the flow (Hoerner, Fluid-Dynamic
Drag, ch. 3: about 1.17 for a square plate, 1.98 for an infinitely long one;
default 1.2 for the seed's low aspect-ratio panels). ``outside="seed"``
reproduces the seed's cliff instead (C_L = 0, C_D = 0.5 outside the range).

A *symmetric* table (the seed's fin) is given against |alpha|; C_L takes the
sign of alpha (negative for alpha < 0, the seed's rule).

Finite wings (optional, per element: ``aspect_ratio`` AR > 0 and span
efficiency e). A table holds *section* (2-D) coefficients; an element that is
part of a lifting surface of aspect ratio AR sees, by Prandtl's lifting-line
theory (Anderson, Fundamentals of Aerodynamics, 6th ed., sec. 5.3, eqs. 5.62
and 5.70, there with e = e1 for the slope), an induced angle
alpha_i = C_L / (pi e AR) [rad] and an induced drag C_D,i = C_L alpha_i:

    alpha_eff = alpha0 + k (alpha - alpha0),   k = 1 / (1 + a0 / (pi e AR))
    C_L = C_L,table(alpha_eff),   C_D = C_D,table(alpha_eff) + C_L^2 / (pi e AR)

with a0 [1/rad] the neutral section's lift slope at its zero-lift angle
(``zero_lift_alpha``, found on the host where the neutral C_L crosses zero)
and alpha0 the zero-lift angle at the current flap deflection, extrapolated
from the table at that angle with the slope a0 (0 for symmetric tables). On
the linear part of the table this gives exactly the lifting-line slope
a = a0 / (1 + a0 / (pi e AR)) and alpha - alpha_eff = C_L / (pi e AR); the
stall moves to a geometric angle larger by the induced angle, C_L,max is
kept. Beyond the table (flat plate) nothing changes: the blend weight is
measured in alpha_eff, the plate's coefficients use the geometric angle.
AR = 0 leaves the section coefficients as they are (the seed's model,
exactly: k = 1 and C_D,i = 0).

Lifting-line factors per loading (mirror pairs). The factor k above is
lifting-line theory's for a *symmetric* loading (the wing's own angle of
attack, the flaps). A rolling wing is loaded antisymmetrically, and there
the trailing vorticity of the two halves induces less: for an elliptic
planform the antisymmetric mode sin 2 theta of Glauert's Fourier series
solves the monoplane equation with the factor

    k_a = 1 / (1 + 2 a0 / (pi e AR))

(Anderson, sec. 5.3.2, general lift distribution: with c = c0 sin theta the
equation decouples, A_n (1 + n a0 / (pi AR)) = a0 alpha_n / (pi AR), n = 1 for
a uniform angle, n = 2 for one linear in the span; e = 1 there). Strip theory
with k for every loading over-damps roll by k / k_a = (1 + 2 a0 / (pi e AR))
/ (1 + a0 / (pi e AR)) (about 1.25 at AR 6-8). So elements come in mirror
pairs (port and starboard panels of one surface; ``Aircraft.mirror``,
static; no pairs, ``lifting_line = "symmetric"`` in the file: k alone): each pair's
angle changes from the zero-lift angle, Delta = alpha - alpha0 (per element,
its own alpha0 at its own flap deflection), split into a symmetric part
s = (Delta + Delta_partner) / 2 and an antisymmetric one
d = (Delta - Delta_partner) / 2 (roll rate, aileron, sideslip with dihedral),
and

    alpha_eff = alpha0 + k s + k_a d

(``coefficients(..., partner_loading=Delta_partner)``). A symmetric loading
(d = 0) reads exactly today's alpha_eff, so the lift slope C_L,alpha and the
trim stay the symmetric lifting line's; an element without a partner keeps
k for everything. Why pairs, not a per-element roll correction: the split is
the lifting line's own modal split, needs no rate or control to be singled
out (an aileron's increment, a roll rate's and a sideslip's antisymmetric
share all get k_a), and costs nothing where there are no pairs.
Limits: uniform k and k_a are exact for the elliptic planform only; on a
rectangular wing strip theory keeps the tips fully loaded, and C_lp comes out
about 13 % above Glauert's lifting-line solution for that planform at AR 6
(5 % for taper 0.5), against 44 % with k alone (tests/test_lifting_line.py).
Symmetric tables (given against |alpha|) are split in the signed angle.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax.custom_derivatives import SymbolicZero

from jaxflight.core import vecmath as m
from jaxflight.core.pytree import pytree_dataclass

#: Order of the deflection states along a table's second axis.
DEFLECTION_STATES = ("neutral", "down", "up")
OUTSIDE_MODELS = ("flat_plate", "seed")
SEED_CLIFF_CL = 0.0
SEED_CLIFF_CD = 0.5


@dataclasses.dataclass(frozen=True)
class CoefficientTable:
    """One section's coefficient table, host side (NumPy), as read from a file.

    Attributes:
      name: the table's name in the aircraft file.
      alpha_deg: (K,) strictly increasing angle-of-attack breakpoints [deg].
      cl, cd: (3, K) lift and drag coefficients for deflection states
        (neutral, down, up).
      symmetric: if True, ``alpha_deg`` is |alpha| and C_L is odd in alpha.
      outside: "flat_plate" (default) or "seed" (the seed's cliff).
      cd90: flat-plate drag coefficient normal to the flow.
      cd0_plate: flat-plate drag coefficient along the flow.
      blend_deg: width of the blend from the table's end to the flat plate [deg].
    """

    name: str
    alpha_deg: np.ndarray
    cl: np.ndarray
    cd: np.ndarray
    symmetric: bool = False
    outside: str = "flat_plate"
    cd90: float = 1.2
    cd0_plate: float = 0.02
    blend_deg: float = 10.0

    @staticmethod
    def constant_drag(name: str, cd: float) -> CoefficientTable:
        """A drag-only element (fuselage, landing gear, pod): C_L = 0, C_D = cd at all angles."""
        alpha = np.array([-180.0, 180.0])
        return CoefficientTable(
            name=name,
            alpha_deg=alpha,
            cl=np.zeros((3, 2)),
            cd=np.full((3, 2), float(cd)),
        )

    @property
    def critical_angles_deg(self) -> tuple[float, float]:
        """(negative, positive) stall angles: where neutral C_L is smallest and largest [deg]."""
        cl = self.cl[0]
        if self.symmetric:
            hi = float(self.alpha_deg[int(np.argmax(cl))])
            return -hi, hi
        return float(self.alpha_deg[int(np.argmin(cl))]), float(self.alpha_deg[int(np.argmax(cl))])


@pytree_dataclass
class TableArrays:
    """Coefficient tables of all E elements of an aircraft, padded to K breakpoints.

    Shorter tables are padded past their end with +1 deg steps and repeated
    end values (zero slope); ``alpha_max`` marks each table's real end.

    Attributes:
      knots: (E, K) breakpoints [deg].
      cl, cd: (E, 3, K) coefficients for (neutral, down, up).
      alpha_min, alpha_max: (E,) range of each table [deg].
      symmetric: (E,) 1.0 for a table in |alpha| with odd C_L, else 0.0.
      seed_cliff: (E,) 1.0 for the seed's cliff outside the range, else 0.0.
      cd90, cd0_plate, blend_deg: (E,) flat-plate model parameters.
      zero_lift_alpha: (E,) angle where the neutral C_L crosses zero [deg]
        (0 for symmetric tables): where the lifting-line slope a0 is taken.
      aspect_ratio: (E,) aspect ratio of the lifting surface the element
        belongs to (b^2 / S of the whole wing, not of the panel); 0: section
        coefficients, no finite-wing correction.
      span_efficiency: (E,) span efficiency e (1: elliptic loading) [-].
    """

    knots: jnp.ndarray
    cl: jnp.ndarray
    cd: jnp.ndarray
    alpha_min: jnp.ndarray
    alpha_max: jnp.ndarray
    symmetric: jnp.ndarray
    seed_cliff: jnp.ndarray
    cd90: jnp.ndarray
    cd0_plate: jnp.ndarray
    blend_deg: jnp.ndarray
    zero_lift_alpha: jnp.ndarray
    aspect_ratio: jnp.ndarray
    span_efficiency: jnp.ndarray


def zero_lift_angle(table: CoefficientTable) -> float:
    """Where the neutral C_L crosses zero [deg], by linear interpolation (0 for symmetric tables).

    Of several crossings the one nearest 0 deg on a rising segment; without a
    rising crossing, the table's angle nearest 0 deg (clipped to its range);
    0 for a table without lift.
    """
    a, cl = np.asarray(table.alpha_deg, np.float64), np.asarray(table.cl[0], np.float64)
    if table.symmetric or not np.any(cl):
        return 0.0
    crossings = []
    for k in range(len(a) - 1):
        if cl[k] == 0.0 and (k == 0 or cl[k] > cl[k - 1] or cl[k + 1] > cl[k]):
            crossings.append(a[k])
        elif cl[k] < 0.0 < cl[k + 1]:
            crossings.append(a[k] - cl[k] * (a[k + 1] - a[k]) / (cl[k + 1] - cl[k]))
    if cl[-1] == 0.0 and len(a) > 1 and cl[-1] > cl[-2]:
        crossings.append(a[-1])
    if not crossings:
        return float(np.clip(0.0, a[0], a[-1]))
    return float(min(crossings, key=abs))


def stack_tables(tables: Sequence[CoefficientTable], aspect_ratio=None, span_efficiency=None) -> TableArrays:
    """Pad and stack per-element tables into one ``TableArrays`` (NumPy float64 leaves).

    ``aspect_ratio``, ``span_efficiency``: (E,) per element (default 0: section
    coefficients, and 1).
    """
    n = len(tables)
    aspect_ratio = np.zeros(n) if aspect_ratio is None else np.asarray(aspect_ratio, np.float64)
    span_efficiency = np.ones(n) if span_efficiency is None else np.asarray(span_efficiency, np.float64)
    k_max = max(len(t.alpha_deg) for t in tables)
    knots, cls, cds = [], [], []
    for t in tables:
        pad = k_max - len(t.alpha_deg)
        a = np.asarray(t.alpha_deg, dtype=np.float64)
        knots.append(np.concatenate([a, a[-1] + np.arange(1, pad + 1, dtype=np.float64)]))
        cls.append(np.pad(np.asarray(t.cl, np.float64), ((0, 0), (0, pad)), mode="edge"))
        cds.append(np.pad(np.asarray(t.cd, np.float64), ((0, 0), (0, pad)), mode="edge"))
    return TableArrays(
        knots=np.stack(knots),
        cl=np.stack(cls),
        cd=np.stack(cds),
        alpha_min=np.array([t.alpha_deg[0] for t in tables], np.float64),
        alpha_max=np.array([t.alpha_deg[-1] for t in tables], np.float64),
        symmetric=np.array([float(t.symmetric) for t in tables]),
        seed_cliff=np.array([float(t.outside == "seed") for t in tables]),
        cd90=np.array([t.cd90 for t in tables], np.float64),
        cd0_plate=np.array([t.cd0_plate for t in tables], np.float64),
        blend_deg=np.array([t.blend_deg for t in tables], np.float64),
        zero_lift_alpha=np.array([zero_lift_angle(t) for t in tables], np.float64),
        aspect_ratio=aspect_ratio,
        span_efficiency=span_efficiency,
    )


def _slope_changes(knots, values):
    """Change of slope at each breakpoint: (..., K-1) for values (..., K)."""
    slopes = (values[..., 1:] - values[..., :-1]) / (knots[..., 1:] - knots[..., :-1])
    return jnp.concatenate([slopes[..., :1], slopes[..., 1:] - slopes[..., :-1]], axis=-1)


def piecewise_linear(x, knots, values):
    """Piecewise-linear interpolation, constant beyond the ends, without search or gather.

    Args:
      x: any shape, the abscissa (same unit as ``knots``).
      knots: (K,) strictly increasing breakpoints (a Python/NumPy sequence or array).
      values: (K,) ordinates.
    Returns:
      array like ``x``: exactly ``values[k]`` at ``knots[k]`` (to rounding).
    """
    knots = jnp.asarray(knots)
    values = jnp.asarray(values)
    x = jnp.clip(x, knots[0], knots[-1])
    return _ramp_sum(x, knots, values) + jnp.zeros_like(x)


def _ramp_sum(xc, knots, values):
    """values[0] + sum_k ds_k max(xc - knot_k, 0): the piecewise-linear table ``values`` (K,) at xc."""
    ds = _slope_changes(knots, values)
    out = values[0]
    for k in range(knots.shape[-1] - 1):
        out = out + ds[k] * jnp.maximum(xc - knots[k], 0.0)
    return out


def _blend(v, down, up):
    """(3, ...) neutral / flap-down / flap-up rows -> (...) values at this deflection."""
    return v[0] + down * (v[1] - v[0]) + up * (v[2] - v[0])


def _blended_ramp_sum(xc, knots, rows, down, up):
    """``_ramp_sum`` of the table ``_blend(rows, down, up)``, blended per breakpoint, not per table.

    The value and the slope changes are linear in the rows, so the blend is
    taken of the rows' own slope changes (E tables' worth of constants), one
    breakpoint at a time: with per-lane (down, up) nothing of shape (N, K) is
    built (the blended (N, K) tables, and their slopes, each took an XLA
    kernel of their own and a pass over memory per element).
    """
    ds = _slope_changes(knots, rows)  # (3, K-1)
    out = _blend(rows[:, 0], down, up)
    for k in range(knots.shape[-1] - 1):
        out = out + _blend(ds[:, k], down, up) * jnp.maximum(xc - knots[k], 0.0)
    return out


def _blended_slope(xc, knots, rows, down, up):
    """d/dxc of ``_blended_ramp_sum`` (the slope of the blended table at xc, 0 beyond its ends)."""
    ds = _slope_changes(knots, rows)
    return sum(_blend(ds[:, k], down, up) * (xc > knots[k]) for k in range(knots.shape[-1] - 1))


@jax.custom_jvp
def _blended_lookup(xc, down, up, knots, rows):
    """The table ``rows`` (3, K), blended to the deflection (down, up), at the clipped angle xc [deg]."""
    return _blended_ramp_sum(xc, knots, rows, down, up)


def _blended_lookup_jvp(primals, tangents):
    """The lookup's derivative without one saved ramp and mask per breakpoint.

    Differentiating ``_ramp_sum`` as written keeps, for reverse mode, every
    breakpoint's ramp and its mask (the largest share of the step's residuals).
    Here: slope(xc) dxc, the flap's effect as the difference of two lookups
    per deflection direction, and (only when the table itself has a tangent,
    as when fitting it) the lookup of the blended tangent table. Tangents of
    the breakpoints fall back to differentiating the formula.
    """
    xc, down, up, knots, rows = primals
    dxc, ddown, dup, dknots, drows = tangents
    if not isinstance(dknots, SymbolicZero):
        filled = tuple(jnp.zeros_like(p) if isinstance(t, SymbolicZero) else t for p, t in zip(primals, tangents))
        return jax.jvp(_blended_lookup.fun, primals, filled)
    out = _blended_ramp_sum(xc, knots, rows, down, up)
    tangent = jnp.zeros_like(out)
    if not isinstance(dxc, SymbolicZero):
        tangent = tangent + _blended_slope(xc, knots, rows, down, up) * dxc
    if not (isinstance(ddown, SymbolicZero) and isinstance(dup, SymbolicZero)):
        neutral = _ramp_sum(xc, knots, rows[0])
        if not isinstance(ddown, SymbolicZero):
            tangent = tangent + ddown * (_ramp_sum(xc, knots, rows[1]) - neutral)
        if not isinstance(dup, SymbolicZero):
            tangent = tangent + dup * (_ramp_sum(xc, knots, rows[2]) - neutral)
    if not isinstance(drows, SymbolicZero):
        tangent = tangent + _blended_ramp_sum(xc, knots, drows, down, up)
    return out, tangent


_blended_lookup.defjvp(_blended_lookup_jvp, symbolic_zeros=True)


def _scaled(value, scale, offset):
    """scale * value + offset, skipping the parts that are None."""
    if scale is not None:
        value = value * scale
    if offset is not None:
        value = value + offset
    return value


def _smoothstep(u):
    u = m.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


_DEG_PER_RAD = 180.0 / np.pi


def lifting_line(table: TableArrays, e: int, down, up):
    """``lifting_line_row`` of element ``e`` (static index) of ``table``."""
    return lifting_line_row(jax.tree_util.tree_map(lambda x: x[e], table), down, up)


def lifting_line_terms(table: TableArrays):
    """What ``lifting_line_row`` reads of a table that depends on the table alone, for any leading axes.

    Computed once for all E elements (``jaxflight.core.elements.element_params``)
    instead of once per element inside the unrolled kernel: the same
    operations in the same order (so the same numbers), on (E,) arrays, which
    makes the step's trace (and program) smaller.

    Args:
      table: ``TableArrays`` with leaves (..., K) / (..., 3, K) / (...).
    Returns:
      (a0_deg, induced, cl_ref): the neutral C_L slope on the segment that
      starts at or before ``zero_lift_alpha`` [1/deg] (...), before any
      dispersion; 1 / (pi e AR) (...) (0 without a finite wing); each
      deflection row's C_L at ``zero_lift_alpha`` (..., 3).
    """
    knots, rows, x_ref = table.knots, table.cl, table.zero_lift_alpha
    num = knots.shape[-1]
    ds = _slope_changes(knots[..., None, :], rows)  # (..., 3, K-1)
    a0_deg = sum(ds[..., 0, k] * (x_ref >= knots[..., k]) for k in range(num - 1))
    span = table.span_efficiency * table.aspect_ratio
    finite = span > 0.0
    induced = jnp.where(finite, 1.0 / (np.pi * jnp.where(finite, span, 1.0)), 0.0)
    cl_ref = []
    for j in range(3):
        out = rows[..., j, 0]
        for k in range(num - 1):
            out = out + ds[..., j, k] * jnp.maximum(x_ref - knots[..., k], 0.0)
        cl_ref.append(out)
    return a0_deg, induced, jnp.stack(cl_ref, axis=-1)


def lifting_line_row(table: TableArrays, down, up, cl_scale=None, cl_offset=None, terms=None, antisymmetric=False):
    """Lifting-line quantities of one element at flap deflection (down, up) (see the module doc).

    Args:
      table: one element's ``TableArrays`` row.
      down, up: () flap deflection towards the down / up table, each in [0, 1].
      cl_scale, cl_offset: a lane's change of the C_L table (``s * table + o``;
        ``jaxflight.core.dispersion``) or None: the slope a0 and the zero-lift
        angle are those of the changed table, so that a dispersion applied in
        the step equals the same dispersion baked into the table.
      terms: ``lifting_line_terms(table)`` if already computed, or None.
      antisymmetric: also return 1 - k_a, k_a = 1 / (1 + 2 a0 / (pi e AR)), the
        factor of an antisymmetric loading (module doc), as a fourth entry.
    Returns:
      (one_minus_k, alpha0_deg, induced): 1 - k with k = 1 / (1 + a0 / (pi e AR));
      the zero-lift angle at this deflection [deg]; 1 / (pi e AR) (0 without
      a finite wing, and then 1 - k = 0 exactly); with ``antisymmetric``,
      (one_minus_k, alpha0_deg, induced, one_minus_k_a).
    """
    a0_table, induced, cl_rows = lifting_line_terms(table) if terms is None else terms
    x_ref = table.zero_lift_alpha
    a0_deg = jnp.maximum(_scaled(a0_table, cl_scale, None), 0.0)
    one_minus_k = 1.0 - 1.0 / (1.0 + a0_deg * _DEG_PER_RAD * induced)
    cl_ref = _scaled(_blend(m.unstack(cl_rows), down, up), cl_scale, cl_offset)
    sloped = a0_deg > 0.0
    alpha0 = x_ref - jnp.where(sloped, cl_ref / jnp.where(sloped, a0_deg, 1.0), 0.0)
    alpha0 = (1.0 - table.symmetric) * alpha0
    if antisymmetric:
        one_minus_k_a = 1.0 - 1.0 / (1.0 + 2.0 * a0_deg * _DEG_PER_RAD * induced)
        return one_minus_k, alpha0, induced, one_minus_k_a
    return one_minus_k, alpha0, induced


def loading_angle(alpha_deg, deflection, table: TableArrays, *, cl_scale=None, cl_offset=None, lifting_line=None):
    """Delta = alpha - alpha0 [deg]: one element's angle from its zero-lift angle at its deflection.

    What an element's mirror partner reads of it (``coefficients``'
    ``partner_loading``; module doc). Signed, also for symmetric tables
    (there alpha0 = 0). Arguments as ``coefficients``'.
    """
    d = m.clip(deflection, -1.0, 1.0)
    _, alpha0, _ = lifting_line_row(table, m.maximum(d, 0.0), m.maximum(-d, 0.0), cl_scale, cl_offset, lifting_line)
    return alpha_deg - alpha0


def element_coefficients(alpha_deg, sin_alpha, cos_alpha, deflection, table: TableArrays, e: int, *,
                         cl_scale=None, cl_offset=None, cd_scale=None, cd_offset=None):
    """C_L and C_D of element ``e`` (static index) of ``table``: ``coefficients`` of its rows."""
    return coefficients(alpha_deg, sin_alpha, cos_alpha, deflection, jax.tree_util.tree_map(lambda x: x[e], table),
                        cl_scale=cl_scale, cl_offset=cl_offset, cd_scale=cd_scale, cd_offset=cd_offset)


def coefficients(alpha_deg, sin_alpha, cos_alpha, deflection, table: TableArrays, *, cl_scale=None, cl_offset=None,
                 cd_scale=None, cd_offset=None, lifting_line=None, partner_loading=None):
    """C_L and C_D of one element at one angle of attack and deflection.

    Args:
      alpha_deg: () angle of attack in (-180, 180] [deg].
      sin_alpha, cos_alpha: () its sine and cosine (passed in: the caller has
        them from the velocity components, and trig would cost a libm call).
      deflection: () flap deflection, clipped to [-1, 1] (+1 = down table).
      table: one element's ``TableArrays`` row: knots (K,), cl and cd (3, K),
        the rest ().
      cl_scale, cl_offset, cd_scale, cd_offset: () per-lane changes of the
        table values (``jaxflight.core.dispersion``), or None: the lookup
        becomes s * lookup + o, which is the lookup of the table s * values + o.
      lifting_line: ``lifting_line_terms(table)`` if already computed, or None.
      partner_loading: () the mirror partner's ``loading_angle`` [deg], or
        None (no partner: the symmetric factor k for every loading). With a
        partner the loading is split into its symmetric and antisymmetric
        parts, read with k and k_a (module doc); equal to the partner's own
        angle, it gives the unpaired result to the last bit.
    Returns:
      (cl, cd): two () arrays.
    """
    knots = table.knots
    symmetric = table.symmetric
    if partner_loading is None:  # (in the order of the operations before pairs: the same program)
        x = alpha_deg + symmetric * (jnp.abs(alpha_deg) - alpha_deg)
        odd_sign = 1.0 + symmetric * (jnp.where(alpha_deg < 0.0, -1.0, 1.0) - 1.0)
    d = m.clip(deflection, -1.0, 1.0)
    down = m.maximum(d, 0.0)
    up = m.maximum(-d, 0.0)
    if partner_loading is None:
        # finite wing: the table is read at the effective angle (a no-op without one: 1 - k = 0)
        one_minus_k, alpha0, induced = lifting_line_row(table, down, up, cl_scale, cl_offset, lifting_line)
        x = x - one_minus_k * (x - alpha0)
    else:
        # a mirror pair: the symmetric part with k, the antisymmetric with k_a, in the signed angle
        one_minus_k, alpha0, induced, one_minus_k_a = lifting_line_row(table, down, up, cl_scale, cl_offset,
                                                                       lifting_line, antisymmetric=True)
        delta = alpha_deg - alpha0
        alpha_eff = alpha_deg - one_minus_k * (0.5 * (delta + partner_loading)) \
            - one_minus_k_a * (0.5 * (delta - partner_loading))
        x = alpha_eff + symmetric * (jnp.abs(alpha_eff) - alpha_eff)
        odd_sign = 1.0 + symmetric * (jnp.where(alpha_eff < 0.0, -1.0, 1.0) - 1.0)

    xc = m.clip(x, table.alpha_min, table.alpha_max)
    cl_t = _scaled(_blended_lookup(xc, down, up, knots, table.cl), cl_scale, cl_offset) * odd_sign
    cd_t = _scaled(_blended_lookup(xc, down, up, knots, table.cd), cd_scale, cd_offset)
    cd_t = cd_t + induced * cl_t * cl_t

    beyond = m.maximum(x - table.alpha_max, table.alpha_min - x)
    # times the reciprocal, not a division: XLA:CPU gives every divide a kernel of its own (and
    # copies its inputs' computation into it), in the derivative once per tangent direction
    w = _smoothstep(beyond * (1.0 / table.blend_deg))
    cd90 = table.cd90
    cl_plate = cd90 * sin_alpha * cos_alpha
    cd_plate = table.cd0_plate + cd90 * sin_alpha * sin_alpha
    cl = cl_t + w * (cl_plate - cl_t)
    cd = cd_t + w * (cd_plate - cd_t)

    outside = (beyond > 0.0) & (table.seed_cliff > 0.5)
    cl = jnp.where(outside, SEED_CLIFF_CL, cl)
    cd = jnp.where(outside, SEED_CLIFF_CD, cd)
    return cl, cd
