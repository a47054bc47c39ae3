"""The element loads summed over an aircraft's elements: the unrolled kernel and the vectorised formulation.

``unrolled_element_sum``: the element loop unrolled (E static) into a few
fused XLA kernels, the fastest step. ``vectorised_element_sum``: the same
sums on (E,) arrays (``vmap`` over the elements), a smaller program, faster
to compile, and the formulation the derivative rule
(``jaxflight.core.element_rule``) differentiates. Per-element physics:
``jaxflight.core.elements``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxflight.core import vecmath as m
from jaxflight.core.elements import (
    ElementParams,
    element_axes_in,
    element_loading,
    element_loads,
    element_view,
    partner_order,
    vectorisable,
)

# Elements per XLA kernel. Each group's partial sums (and angles, stall flag) are computed in
# one kernel (``vecmath.materialize``; XLA drops outputs nobody uses). One kernel for all eight
# elements of the seed's plane ran out of vector registers (a third of its instructions were
# spills); kernels of 4 elements were fastest on AVX-512 and AVX2 (30 -> 37 M steps/s on one
# core, 3 and 5 slower), and the extra pass over memory costs less than the spills did.
_ELEMENTS_PER_KERNEL = 4


def _materialize_loads(force, moment, stall, alphas):
    dtype = jnp.result_type(*force, *moment)
    out = m.materialize(*force, *moment, *alphas, stall.astype(dtype))
    return out[0:3], out[3:6], out[-1] > 0.5, list(out[6:-1])


def unrolled_element_sum(params: ElementParams, v_air, omega, surfaces, density, force0):
    """The element loop unrolled (E static), summed in element order, in kernels of 4 elements.

    With mirror pairs (``params.mirror``) a paired element reads its partner's
    ``element_loading`` (the partner's angle, computed once more here: XLA
    shares it where it can); unpaired elements are computed as without pairs.
    """
    num = params.area.shape[0]
    force, moment = force0, (0.0, 0.0, 0.0)
    stall = jnp.asarray(False)
    alphas = []
    mirror = params.mirror or (-1,) * num
    for e in range(num):
        partner = None if mirror[e] < 0 else element_loading(element_view(params, mirror[e]), v_air, omega, surfaces)
        f, mo, alpha, st = element_loads(element_view(params, e), v_air, omega, surfaces, density, partner)
        force, moment = m.add(force, f), m.add(moment, mo)
        stall = stall | st
        alphas.append(alpha)
        if (e + 1) % _ELEMENTS_PER_KERNEL == 0 or e + 1 == num:
            force, moment, stall, alphas = _materialize_loads(force, moment, stall, alphas)
    return force, moment, alphas, stall


def vectorised_element_sum(params: ElementParams, v_air, omega, surfaces, density, force0):
    """The same sums as ``summed_element_loads``, computed on (E,) arrays (``vmap`` over elements).

    The formulation the derivative rule differentiates: one graph of E-wide
    operations instead of E unrolled scalar graphs (small, and fast to compile).
    Returns (force 3-tuple, moment 3-tuple, alphas list of E (), stall () float).
    """
    return vectorised_sums(params, per_element((v_air, omega, surfaces, density), params), force0)


def per_element(condition, params: ElementParams):
    """The flight condition (v_air, omega, surfaces, density) broadcast over the E elements."""
    num = params.area.shape[0]
    return jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (num,) + jnp.shape(x)), condition)


def sum_over_elements(*arrays):
    """Sums over the leading (element) axis of several (E, ...) arrays, in one kernel (``vecmath.sum_along``)."""
    return m.sum_along(0, *arrays)


def partner_loadings(params: ElementParams, condition_e):
    """(E,) the loading each element reads as its partner's (``partner_order``), or None without pairs.

    ``params`` from ``vectorisable``; ``condition_e`` the condition broadcast
    over the elements (``per_element``; its density is not read).
    """
    if params.mirror is None:
        return None
    own = jax.vmap(element_loading, in_axes=(element_axes_in(params), 0, 0, 0))(params, *condition_e[:3])
    return jnp.stack([own[j] for j in partner_order(params)])


def vectorised_sums(params: ElementParams, condition_e, force0):
    params = vectorisable(params)
    partner = partner_loadings(params, condition_e)
    axes = (element_axes_in(params), 0, 0, 0, 0, None if partner is None else 0)
    f, mo, alpha, st = jax.vmap(element_loads, in_axes=axes)(params, *condition_e, partner)
    # Per-element results computed in one kernel, which the sums over the elements read (else
    # each of the six sums recomputes all the per-element aerodynamics).
    dtype = jnp.result_type(*f)
    out = m.materialize(*f, *mo, alpha, st.astype(dtype))
    sums = sum_over_elements(*out[:6])
    force = tuple(f0 + fi for f0, fi in zip(force0, sums[:3]))
    return force, sums[3:6], [out[6][e] for e in range(params.area.shape[0])], jnp.max(out[7], axis=0)

