"""The gate's gradient case compiled by the jaxflight on ``PYTHONPATH``: its loops' kernels, and its time.

    PYTHONPATH=$PWD python benchmarks/gradient_hlo.py OUT_PREFIX
    git archive ca605bc jaxflight | tar -x -C /tmp/old
    PYTHONPATH=/tmp/old python benchmarks/gradient_hlo.py OUT_PREFIX     # an older jaxflight, the same case

The case is ``gate.measure_gradient``'s (``gradient_throughput.build_cases``, written out here so
that an older tree runs it too): ``jax.grad`` of the mean final altitude of N = 256 lanes after
1000 float32 Euler steps, with respect to their initial velocities and per-lane elevators, the
default checkpoint policy; and the forward pass. Prints, for each, the compile time, the best of 5
run times and ``feature_costs.hlo_counts`` of its innermost loop, and writes the HLO texts to
``OUT_PREFIX_forward.hlo`` / ``OUT_PREFIX_grad.hlo`` (docs/performance.md reads them).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

sys.path.append(str(Path(__file__).resolve().parent.parent))  # benchmarks/, after the jaxflight on PYTHONPATH


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    prefix = argv[0] if argv else "gradient"
    import jax
    import jax.numpy as jnp

    import jaxflight as jf
    from benchmarks import step_throughput as st
    from benchmarks.feature_costs import hlo_counts

    n, steps = 256, 1000
    aircraft = jf.bourg()
    init = jf.initial_state(**st._initial_states(n))
    init = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32) if x.dtype == jnp.float64 else x, init)

    def loss(velocity0, elevator):
        def one(position, velocity, quaternion, omega, status, elev):
            s0 = jf.State(position, velocity, quaternion, omega, status)
            final, _ = jf.rollout(aircraft, s0, jf.Controls(throttle=jnp.float32(0.55), elevator=elev), 0.01, steps,
                                  record_every=steps, checkpoint="step")
            return final.position[2]
        z = jax.vmap(one)(init.position, velocity0, init.quaternion, init.angular_velocity, init.status, elevator)
        return jnp.mean(z)

    args = (init.velocity, jnp.full((n,), -0.05, jnp.float32))
    out = {}
    for name, fn in (("forward", loss), ("grad", jax.grad(loss, argnums=(0, 1)))):
        t0 = time.perf_counter()
        compiled = jax.jit(fn).lower(*args).compile()
        compile_s = time.perf_counter() - t0
        text = compiled.as_text()
        Path(f"{prefix}_{name}.hlo").write_text(text)
        jax.block_until_ready(compiled(*args))
        best = float("inf")
        for _ in range(5):
            t = time.perf_counter()
            jax.block_until_ready(compiled(*args))
            best = min(best, time.perf_counter() - t)
        out[name] = {"compile_s": round(compile_s, 1), "best_s": best, "innermost_loop": hlo_counts(text)}
    out["gradient_over_forward_rate"] = out["forward"]["best_s"] / out["grad"]["best_s"]
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
