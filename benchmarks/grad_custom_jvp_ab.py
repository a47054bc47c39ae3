"""A/B in one process: reverse-mode gradient through an Euler rollout with and without the custom JVPs.

    python benchmarks/grad_custom_jvp_ab.py 256 200     # N, steps

"custom_jvps" is jaxflight as shipped: the angle of attack differentiates as atan2
(``vecmath.unit_angle``) and the table lookup by its slope and flap differences
(``tables._blended_lookup``). "differentiated_formulas" swaps both for their
undecorated functions, so JAX differentiates the Horner polynomial, the octant
reflections and every breakpoint's ramp (what the code did before). Same
inputs, XLA's default flags; compile time, XLA temp memory, and the best of 3
alternating timings of each.
"""

from __future__ import annotations

import sys
import time

import jax
import jax.numpy as jnp

import jaxflight as jf
from jaxflight.core import vecmath as _math
from jaxflight.core import tables


def main(n: int, steps: int) -> None:
    aircraft = jf.bourg()
    states = jf.initial_state(altitude=1000.0, airspeed=jnp.linspace(45.0, 65.0, n))
    controls = jf.Controls(throttle=0.5, elevator=0.05)
    shipped = (_math.unit_angle, tables._blended_lookup)
    formulas = (lambda s, c, y=None, x=None: _math._unit_angle.fun(s, c), tables._blended_lookup.fun)
    compiled, grads = {}, {}
    for name, (angle, lookup) in (("custom_jvps", shipped), ("differentiated_formulas", formulas)):
        _math.unit_angle, tables._blended_lookup = angle, lookup
        jax.clear_caches()

        def loss(c, s):
            return jf.rollout(aircraft, s, c, 0.01, steps)[0].velocity[2]

        g = jax.jit(jax.vmap(jax.grad(loss), in_axes=(None, 0)))
        t0 = time.perf_counter()
        compiled[name] = g.lower(controls, states).compile()
        compile_s = time.perf_counter() - t0
        temp = compiled[name].memory_analysis().temp_size_in_bytes / 2**20
        print(f"{name}: compile {compile_s:.1f} s, XLA temp {temp:.1f} MiB", flush=True)
    _math.unit_angle, tables._blended_lookup = shipped
    best = dict.fromkeys(compiled, float("inf"))
    for _ in range(3):
        for name, fn in compiled.items():
            jax.block_until_ready(fn(controls, states))
            t0 = time.perf_counter()
            grads[name] = jax.block_until_ready(fn(controls, states))
            best[name] = min(best[name], time.perf_counter() - t0)
    for name, t in best.items():
        print(f"{name}: {n * steps / t / 1e6:.4f} M aircraft-steps/s (grad, N = {n}, {steps} steps, float32 Euler)")
    a, b = (jnp.stack(jax.tree_util.tree_leaves(grads[k])) for k in compiled)
    print(f"speed-up {best['differentiated_formulas'] / best['custom_jvps']:.2f}x; "
          f"max relative gradient difference {float(jnp.max(jnp.abs(a - b)) / jnp.max(jnp.abs(b))):.1e}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 256, int(sys.argv[2]) if len(sys.argv) > 2 else 200)
