"""A/B in one process: reverse-mode gradient through an Euler rollout, unit_angle's custom JVP vs the polynomial's.

    python benchmarks/grad_unit_angle_ab.py 256 200     # N, steps

The "polynomial" variant differentiates the angle's Horner polynomial and octant reflections
(what JAX does without the custom JVP); "custom_jvp" is jaxflight's (atan2's derivative).
Both are compiled with XLA's default flags and timed alternately, best of 3.
"""
import sys, time
import jax, jax.numpy as jnp
import jaxflight as jf
from jaxflight import _math as m
N, S = int(sys.argv[1]), int(sys.argv[2])
ac = jf.bourg()
states = jf.initial_state(altitude=1000.0, airspeed=jnp.linspace(45.0, 65.0, N))
c0 = jf.Controls(throttle=0.5, elevator=0.05)
custom = m.unit_angle
poly = lambda s, c, y=None, x=None: m._unit_angle.fun(s, c)
compiled = {}
for name, fn in (("custom_jvp", custom), ("polynomial", poly)):
    m.unit_angle = fn
    jax.clear_caches()
    loss = lambda c, s: jf.rollout(ac, s, c, 0.01, S)[0].velocity[2]
    g = jax.jit(jax.vmap(jax.grad(loss), in_axes=(None, 0)))
    t0 = time.perf_counter(); compiled[name] = g.lower(c0, states).compile(); tc = time.perf_counter() - t0
    mem = compiled[name].memory_analysis().temp_size_in_bytes / 2**20
    print(f"{name}: compile {tc:.1f} s, XLA temp {mem:.1f} MiB", flush=True)
best = {k: 1e9 for k in compiled}
for _ in range(3):
    for k, c in compiled.items():
        jax.block_until_ready(c(c0, states))
        t0 = time.perf_counter(); out = c(c0, states); jax.block_until_ready(out); best[k] = min(best[k], time.perf_counter() - t0)
for k in best:
    print(f"{k}: {N * S / best[k] / 1e6:.4f} M aircraft-steps/s (grad, N={N}, {S} steps, float32 Euler)")
print(f"ratio custom/polynomial: {best['polynomial'] / best['custom_jvp']:.2f}x")
