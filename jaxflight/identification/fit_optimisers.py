"""The fit's optimisers on the normalised variables: box-constrained Levenberg-Marquardt, Adam, L-BFGS.

Each takes ``evaluate(x, cont_scale=1.0, freeze=False) -> dict(cost, g, a, ...)``
(``fit_segments.normal_equations`` at the problem's data), the bounds
``lo``/``hi``, a step budget and the history lists it appends to, and returns
the new x (and, for LM and L-BFGS, whether it converged). The small per-step
updates are jitted (eager small operations each cost a compile).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxflight.core.compilation import lazy_jit

_DEBUG = False

def _solve(a, g, lam, free_mask):
    """LM step: (A + lam * diag(A)) dx = -g over the free variables (others held: dx = 0)."""
    d = jnp.maximum(jnp.diagonal(a), 1e-9 * jnp.max(jnp.diagonal(a)) + 1e-12)
    m = free_mask.astype(a.dtype)
    a_red = (a + lam * jnp.diag(d)) * m[:, None] * m[None, :] + jnp.diag(1.0 - m)
    return -jnp.linalg.solve(a_red, g * m)


#: active-set passes of the box-constrained LM step (each holds the variables a step pushes out of the box)
_ACTIVE_SET_PASSES = 5


@lazy_jit
def lm_trial(a, g, lam, x, lo, hi):
    """One trial point of a box-constrained LM step: clip(x + dx, lo, hi) and dx.

    Variables at a bound that the step would push outward are held (active set)
    and the step is re-solved for the rest, up to ``_ACTIVE_SET_PASSES`` times;
    once no variable is pushed out the passes repeat the same solve. One compiled
    program for the whole step (eager small operations each cost a compile).
    """
    def one_pass(free, _):
        dx = _solve(a, g, lam, free)
        push = ((x <= lo) & (dx < 0)) | ((x >= hi) & (dx > 0))
        return free & ~push, dx

    _, dxs = jax.lax.scan(one_pass, jnp.ones_like(x, dtype=bool), None, length=_ACTIVE_SET_PASSES)
    dx = dxs[-1]
    return jnp.clip(x + dx, lo, hi), dx




def progress_bar(total, progress):
    if progress is None:
        progress = total > 50
    if not progress:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover
        return None
    return tqdm(total=total, desc="fit", unit="it")


def _tick(bar, cost, phase):
    if bar is not None:
        bar.update(1)
        bar.set_postfix(phase=phase, cost=f"{cost:.4g}")


def levenberg_marquardt(evaluate, x, lo, hi, steps, tol, history, phases, name, bar, freeze=False):
    """Levenberg-Marquardt with box projection; returns (x, converged)."""
    if steps <= 0:
        return x, False
    ev = evaluate(x, freeze=freeze)
    cost = float(ev["cost"])
    lam = 1e-3
    converged = False
    for _ in range(steps):
        accepted = False
        for _ in range(10):
            x_new, dx = lm_trial(ev["a"], ev["g"], lam, x, lo, hi)
            ev_new = evaluate(x_new, freeze=freeze)
            cost_new = float(ev_new["cost"])
            if np.isfinite(cost_new) and cost_new < cost:
                accepted = True
                break
            lam *= 8.0
        if not accepted:
            converged = True  # no descent direction left at this damping: at a minimum (to rounding)
            history.append(cost)
            phases.append(name)
            _tick(bar, cost, name)
            break
        rel = (cost - cost_new) / max(cost, 1e-300)
        if _DEBUG:
            pred_red = -float(jnp.vdot(ev["g"], dx)) * 2 - float(jnp.vdot(dx, ev["a"] @ dx))
            print(f"  lm {name} lam={lam:.2e} cost {cost:.6g} -> {cost_new:.6g} predicted {cost - pred_red:.6g} "
                  f"|dx|={float(jnp.max(jnp.abs(dx))):.3g}")
        x, ev, cost = x_new, ev_new, cost_new
        lam = max(lam / 4.0, 1e-9)
        history.append(cost)
        phases.append(name)
        _tick(bar, cost, name)
        if rel < tol:
            converged = True
            break
    return x, converged


@lazy_jit
def _adam_init(x):
    import optax

    return optax.adam(1.0).init(x)  # Adam's moments do not depend on the learning rate


@lazy_jit
def _adam_update(g, state, x, lo, hi, lr):
    """One projected Adam step on the cost, whose gradient is 2 g (g = J^T r)."""
    import optax

    updates, state = optax.adam(lr).update(2.0 * g, state, x)
    return jnp.clip(optax.apply_updates(x, updates), lo, hi), state


@lazy_jit
def _lbfgs_direction(g, state, x):
    """L-BFGS direction for the cost's gradient 2 g, its slope, and the new memory.

    A direction that is not a descent direction is replaced by the gradient (memory reset).
    """
    import optax

    opt = optax.scale_by_lbfgs()
    grad = 2.0 * g
    direction, new_state = opt.update(grad, state, x)
    slope = jnp.vdot(grad, direction)
    descent = slope > 0
    reset = opt.init(x)
    direction = jnp.where(descent, direction, grad)
    new_state = jax.tree_util.tree_map(lambda a, b: jnp.where(descent, a, b), new_state, reset)
    return direction, jnp.where(descent, slope, jnp.vdot(grad, grad)), new_state


@lazy_jit
def _lbfgs_init(x):
    import optax

    return optax.scale_by_lbfgs().init(x)


@lazy_jit
def _line_point(x, direction, t, lo, hi):
    return jnp.clip(x - t * direction, lo, hi)


def adam(evaluate, x, lo, hi, steps, lr, cont_factor, history, phases, bar):
    state = _adam_init(x)
    best_x, best = x, np.inf
    for _ in range(steps):
        ev = evaluate(x, cont_scale=cont_factor)
        cost = float(ev["cost"])
        if not np.isfinite(cost):
            x = best_x
            break
        if cost < best:
            best, best_x = cost, x
        x, state = _adam_update(ev["g"], state, x, lo, hi, lr)
        history.append(cost)
        phases.append("adam")
        _tick(bar, cost, "adam")
    return best_x


def lbfgs(evaluate, x, lo, hi, steps, tol, history, phases, bar):
    """L-BFGS (optax.scale_by_lbfgs directions, as in ``optax.lbfgs``) with a host-side
    backtracking Armijo line search on the already compiled cost; returns (x, converged).

    (``optax.lbfgs``'s own zoom line search would trace the whole cost into a
    ``lax.while_loop`` and compile it a second time.)
    """
    state = _lbfgs_init(x)
    ev = evaluate(x)
    cost, g = float(ev["cost"]), ev["g"]
    converged = False
    for _ in range(steps):
        direction, slope, state = _lbfgs_direction(g, state, x)
        slope = float(slope)
        t, accepted = 1.0, False
        for _ in range(20):
            x_new = _line_point(x, direction, t, lo, hi)
            ev_new = evaluate(x_new)
            cost_new = float(ev_new["cost"])
            if np.isfinite(cost_new) and cost_new <= cost - 1e-4 * t * slope:
                accepted = True
                break
            t *= 0.5
        if not accepted:
            converged = True
            break
        rel = (cost - cost_new) / max(cost, 1e-300)
        x, cost, g = x_new, cost_new, ev_new["g"]
        history.append(cost)
        phases.append("lbfgs")
        _tick(bar, cost, "lbfgs")
        if rel < tol:
            converged = True
            break
    return x, converged


__all__ = ["adam", "lbfgs", "levenberg_marquardt", "lm_trial", "progress_bar"]
