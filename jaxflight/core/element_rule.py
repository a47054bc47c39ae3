"""``summed_element_loads``: the sum of the element loads with a custom JVP (forward and reverse mode).

The value is the unrolled kernel (``jaxflight.core.element_sums``); the
derivative comes from each element's Jacobian with respect to its local flow
(the flight-condition case: rollouts, trims) or from ``jax.jvp`` of the
vectorised formulation (element parameters with tangents: fits). See
``summed_element_loads`` and docs/gradients.md.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax.custom_derivatives import SymbolicZero

from jaxflight.core import vecmath as m
from jaxflight.core.element_sums import (
    partner_loadings,
    per_element,
    sum_over_elements,
    unrolled_element_sum,
    vectorised_element_sum,
    vectorised_sums,
)
from jaxflight.core.elements import (
    DISPERSION_FIELDS,
    ElementParams,
    element_aero,
    element_arms,
    element_axes_in,
    element_kinematics,
    loading_of,
    partner_order,
    vectorisable,
)


@jax.custom_jvp
def summed_element_loads(params: ElementParams, v_air, omega, surfaces, density, force0):
    """Sum of ``element_loads`` over all elements, plus ``force0`` (thrust).

    Args:
      params: ``ElementParams`` with leading axis E.
      v_air, omega: 3-tuples [m/s], [rad/s]; surfaces: 4-tuple (clipped);
      density: () [kg/m^3]; force0: 3-tuple added to the force [N].
    Returns:
      force (3-tuple) [N], moment (3-tuple) [N m], alphas (list of E () [deg]),
      stall (() float: 1.0 if any stall-watched element is beyond its critical angle).

    The value is the unrolled kernel. The derivative (a custom JVP, so forward
    and reverse mode) comes from the element-vectorised formulation
    (``vectorised_element_sum``), and so does the value under differentiation
    (equal to rounding). Two paths, chosen at trace time by which inputs carry
    a tangent:

    * only the flight condition (v_air, omega, surfaces, density; the rollout
      and trim case): the Jacobian of the force and moment with respect to the
      condition, (6, up to 11), assembled from each element's Jacobian with
      respect to its local flow (``element_aero`` by forward mode in at most 6
      directions) and summed over the elements; the tangent is that matrix
      times the condition's tangent. Reverse mode transposes only that small
      product; forward mode with many tangents (``jacfwd``) reuses the matrix;
    * any element parameter (fitting): ``jax.jvp`` of the vectorised formulation.
    """
    if params.kernel == "vectorised":
        return vectorised_element_sum(params, v_air, omega, surfaces, density, force0)
    out = unrolled_element_sum(params, v_air, omega, surfaces, density, force0)
    dtype = jnp.result_type(*out[0], *out[1])
    return out[0], out[1], out[2], out[3].astype(dtype)




def _is_zero(t) -> bool:
    return isinstance(t, SymbolicZero)


def _instantiate(t, like):
    return jnp.zeros(jnp.shape(like), jnp.result_type(like)) if _is_zero(t) else jnp.asarray(t, jnp.result_type(like))


def _summed_element_loads_jvp(primals, tangents):
    params, v_air, omega, surfaces, density, force0 = primals
    t_params, t_v, t_w, t_s, t_rho, t_f0 = tangents
    condition_t = (t_v, t_w, t_s, t_rho)
    has = lambda tree: any(not _is_zero(t) for t in jax.tree_util.tree_leaves(tree, is_leaf=_is_zero))
    if has(t_params):
        return _generic_jvp(primals, tangents)
    if not has(condition_t):
        out = summed_element_loads(*primals)
        zeros = jax.tree_util.tree_map(jnp.zeros_like, out)
        return out, (tuple(_instantiate(t, f) for t, f in zip(t_f0, out[0])), *zeros[1:])
    return _condition_jvp(params, (v_air, omega, surfaces, density), force0, condition_t, t_f0)


def _generic_jvp(primals, tangents):
    """``jax.jvp`` of the vectorised formulation, restricted to the inputs that carry a tangent."""
    params, v_air, omega, surfaces, density, force0 = primals
    t_params, t_v, t_w, t_s, t_rho, t_f0 = tangents
    condition_e = per_element((v_air, omega, surfaces, density), params)
    t_params = _vectorisable_tangent(params, t_params)
    params = vectorisable(params)
    leaves, tree = jax.tree_util.tree_flatten((params, condition_e, force0))
    # tangents of the broadcast condition: broadcast likewise (symbolic zeros stay zero)
    t_condition = jax.tree_util.tree_map(lambda t, x: t if _is_zero(t) else jnp.broadcast_to(t, x.shape),
                                         (t_v, t_w, t_s, t_rho), condition_e, is_leaf=_is_zero)
    t_leaves = jax.tree_util.tree_leaves((t_params, t_condition, t_f0), is_leaf=_is_zero)
    active = [i for i, t in enumerate(t_leaves) if not _is_zero(t)]

    def restricted(*values):
        full = list(leaves)
        for i, v in zip(active, values):
            full[i] = v
        return vectorised_sums(*jax.tree_util.tree_unflatten(tree, full))

    primal, tangent = jax.jvp(restricted, tuple(leaves[i] for i in active),
                              tuple(_instantiate(t_leaves[i], leaves[i]) for i in active))
    stall = jax.lax.stop_gradient(primal[3])
    return (*primal[:3], stall), (*tangent[:3], jnp.zeros_like(stall))


def _vectorisable_tangent(params: ElementParams, t_params: ElementParams) -> ElementParams:
    """The tangent of ``vectorisable(params)``: tuple dispersion fields stacked (zeros where none)."""
    def stack(name, value, t):
        if not isinstance(value, tuple):
            return t
        like = getattr(vectorisable(params), name)
        entries = [None if x is None or ti is None or _is_zero(ti) else ti for x, ti in zip(value, t)]
        if all(x is None for x in entries):
            return SymbolicZero(jax.core.ShapedArray(jnp.shape(like), jnp.result_type(like)))
        zero = jnp.zeros(jnp.shape(like)[:-1], jnp.result_type(like))
        return jnp.stack(jnp.broadcast_arrays(*(zero if x is None else x for x in entries)), axis=-1)

    return t_params.replace(**{f: stack(f, getattr(params, f), getattr(t_params, f)) for f in DISPERSION_FIELDS})


def _local_jacobian(el: ElementParams, condition, partner=None):
    """One element: its force and angle, and their derivatives along each local direction.

    Local directions: the three components of the element's air velocity,
    its control rotation ``turn`` and flap deflection, the density. The
    velocity components and the deflection each take one ``jax.jvp`` of
    ``element_aero`` with only that input varied (only the operations that
    depend on it are differentiated; XLA shares the value between them). The
    other two follow from identities of the element model, exact for any flow:

    * the force is linear in the density and the angle does not depend on it:
      f = rho f1 with f1 the force at unit density, so df/drho = f1;
    * a control rotation turns the element's normal and chord about
      a = n0 x c0 (n' = c, c' = -n: a rotation, since n0 and c0 are
      orthonormal, ``Aircraft.element_axes``), and the element model is
      rotation-equivariant (it reads the flow through v.n, v.c and |v|, and
      builds the force from n and v): f(v, R n, R c) = R f(R^T v, n, c).
      Differentiating at R = I: df/dturn = a x f - J_v (a x v) and
      dalpha/dturn = -grad_v alpha . (a x v).

    Returns (f 3-tuple, alpha, stall, columns): columns is a list of
    (df 3-tuple, dalpha) in the order v_x, v_y, v_z, turn, deflection, density.

    With a mirror partner (``partner``: () the partner's loading, held
    fixed; ``jaxflight.core.tables``) each column also carries d(loading)
    of this element's own ``loading_of`` (what its partner reads), and a
    seventh column is the derivative with respect to ``partner``: each
    column (df 3-tuple, dalpha, dloading). The turn identity holds with the
    partner's loading fixed (a scalar, not turned), and the loading's turn
    derivative is its angle's (alpha0 depends on the deflection only).
    """
    v_air, omega, surfaces, density = condition
    v, turn, deflection = element_kinematics(el, v_air, omega, surfaces)
    dtype = jnp.result_type(*v, turn, density)
    unit = jnp.ones((), dtype)
    paired = partner is not None
    inputs = [*v, jnp.asarray(turn, dtype), jnp.asarray(deflection, dtype)]
    if paired:
        inputs.append(jnp.asarray(partner, dtype))

    def at_unit_density(k, x):
        v_k, turn_k, deflection_k, partner_k = _with(inputs, k, x)
        f, alpha, _ = element_aero(el, v_k, turn_k, deflection_k, unit, partner_k)
        return (f, alpha, loading_of(el, alpha, deflection_k)) if paired else (f, alpha)

    def column(k):  # d(f, alpha[, loading])/d inputs[k] at the actual density
        d = jax.jvp(functools.partial(at_unit_density, k), (inputs[k],), (jnp.ones_like(inputs[k]),))[1]
        return (m.scale(density, d[0]), *d[1:])

    v0, turn0, deflection0, partner0 = _with(inputs, 0, inputs[0])
    f1, alpha, stall = element_aero(el, v0, turn0, deflection0, unit, partner0)
    f = m.scale(density, f1)
    dv = [column(k) for k in range(3)]
    axis = m.cross(m.unstack(el.normal0), m.unstack(el.chord0))
    w = m.cross(axis, v)  # the rate of the element's air velocity, in its own axes, as the element turns
    d_turn = (tuple(a_f - sum(dv[k][0][i] * w[k] for k in range(3)) for i, a_f in enumerate(m.cross(axis, f))),
              -sum(dv[k][1] * w[k] for k in range(3)))
    if not paired:
        return f, alpha, stall, [*dv, d_turn, column(4), (f1, jnp.zeros_like(alpha))]
    zero = jnp.zeros_like(alpha)
    return f, alpha, stall, [*dv, (*d_turn, d_turn[1]), column(4), (f1, zero, zero), column(5)]


def _with(inputs, k, x):
    """(v 3-tuple, turn, deflection, partner loading or None) from ``inputs`` with entry k replaced by x."""
    x_all = [*inputs[:k], x, *inputs[k + 1:]]
    return tuple(x_all[:3]), x_all[3], x_all[4], (x_all[5] if len(x_all) > 5 else None)


@jax.jit
def _element_jacobians(params: ElementParams, condition, partner=None):
    """``_local_jacobian`` of every element ((E,) arrays; ``params`` from ``vectorisable``).

    ``partner``: (E,) the loadings the elements read as their partners'
    (``element_sums.partner_loadings``), or None without mirror pairs.
    Jitted so that its jaxpr is traced once per shape and reused by every
    trace of the rule: a scan's JVP traces its body twice (its fixed point on
    which carries have tangents), and the rule's tracing is most of a gradient's.
    """
    axes = (element_axes_in(params), None, None if partner is None else 0)
    return jax.vmap(_local_jacobian, in_axes=axes)(params, condition, partner)


@jax.jit
def _unrolled_value(params: ElementParams, v_air, omega, surfaces, density, force0):
    """``summed_element_loads``'s value by the unrolled kernel (jitted, as ``_element_jacobians``)."""
    return summed_element_loads(params, v_air, omega, surfaces, density, force0)


def _condition_jvp(params: ElementParams, condition, force0, condition_t, t_f0):
    """The JVP through each element's Jacobian with respect to its local flow (see ``summed_element_loads``).

    Per element e (all elements at once, (E,) arrays), the local tangents are
    linear in the condition's: dv_e = dv + domega x r_e, dturn_e = sum_j
    incidence_mix[e, j] ds_j, ddeflection_e likewise, drho; then
    df_e = J_e (dv_e, dturn_e, ddeflection_e, drho), dm_e = r_e x df_e, and
    the force and moment tangents are their sums over the elements (one
    ``sum_along``). In reverse mode the transpose is as small: the
    cotangents of the E copies of the condition (``spread``) are summed in
    one kernel. Every column is computed even where a condition input has no
    tangent (a zero is instantiated): the rule then traces the same program
    in every pass of a scan's fixed point (``_element_jacobians``' cache), and
    an unused column costs little (the turn and density ones are identities).
    """
    num = params.area.shape[0]
    params = vectorisable(params)
    partner = partner_loadings(params, per_element(condition, params))
    f, alpha, stall, columns = _element_jacobians(params, condition, partner)
    dtype = jnp.result_type(*f)
    # every per-element value in one kernel (the Jacobian is read by the tangent below)
    flat = m.materialize(*[*f, alpha, stall.astype(dtype)] + [c for df, *da in columns for c in (*df, *da)])
    f, alpha, stall = flat[0:3], flat[3], flat[4]
    width = 4 if partner is None else 5  # per column: df (3), dalpha[, dloading]
    cols = [(flat[5 + width * k:8 + width * k], *flat[8 + width * k:5 + width * (k + 1)]) for k in range(len(columns))]
    dv_x, dv_y, dv_z, dturn, ddefl, drho = cols[:6]

    # The value is the unrolled kernel's: the forward pass of a gradient runs at the speed of the
    # plain step (the vectorised value cost 31 against 7.5 us per step at N = 256). With the
    # vectorised kernel the value comes from the pieces computed here already.
    if params.kernel == "unrolled":
        force, moment, alphas, stall_out = _unrolled_value(params, *condition, force0)
    else:
        r = element_arms(params)
        sums = sum_over_elements(*f, *m.cross(r, f))
        force, moment = tuple(f0 + s for f0, s in zip(force0, sums[:3])), sums[3:6]
        alphas, stall_out = [alpha[e] for e in range(num)], jnp.max(stall, axis=0)

    # the tangent: v_air (3), omega (3), surfaces (4), density, copied to the E elements
    t_v, t_w, t_s, t_rho = condition_t
    t_in = [_instantiate(t, x) for t, x in zip((*t_v, *t_w, *t_s, t_rho), (*condition[0], *condition[1],
                                                                           *condition[2], condition[3]))]
    t_e = m.spread(num, *t_in)
    r = element_arms(params)
    dve = m.add(tuple(t_e[0:3]), m.cross(tuple(t_e[3:6]), r))
    ds = t_e[6:10]
    d_turn = sum(params.incidence_mix[:, j] * ds[j] for j in range(len(ds)))
    d_defl = sum(params.deflection_mix[:, j] * ds[j] for j in range(len(ds)))
    local_t = [(dv_x, dve[0]), (dv_y, dve[1]), (dv_z, dve[2]), (dturn, d_turn), (ddefl, d_defl), (drho, t_e[10])]
    if partner is not None:
        # the partner's loading moves with the partner's own local flow: its tangent, reordered
        d_loading = sum(col[2] * t for col, t in local_t)
        local_t.append((cols[6], jnp.stack([d_loading[j] for j in partner_order(params)])))
    d_f = tuple(sum(col[0][c] * t for col, t in local_t) for c in range(3))
    d_alpha = sum(col[1] * t for col, t in local_t)
    d_sums = sum_over_elements(*d_f, *m.cross(r, d_f))
    d_force = tuple(_instantiate(t, fc) + d for t, fc, d in zip(t_f0, force, d_sums[:3]))
    d_moment = tuple(d_sums[3:6])
    d_alphas = [d_alpha[e] for e in range(num)]
    stall_out = jax.lax.stop_gradient(stall_out)
    return (force, moment, alphas, stall_out), (d_force, d_moment, d_alphas, jnp.zeros_like(stall_out))


summed_element_loads.defjvp(_summed_element_loads_jvp, symbolic_zeros=True)
