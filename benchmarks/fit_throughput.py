"""Fit throughput: rollout-gradient evaluations per second and the time to recover the synthetic case.

Measures, on this machine, in float64 (compilation timed apart from running):

1. reverse-mode gradient of a least-squares loss through batched rollouts
   (``jax.grad`` of sum((outputs - target)^2) over R records x T steps with respect
   to the aircraft's lift tables and mass): gradient evaluations/s and record-steps/s;
2. the fit's Jacobian/normal-equation evaluation over all segments, with the
   default central differences ("central") and with ``jax.jacfwd`` ("forward"),
   and how closely the two agree (relative difference of J^T J and J^T r);
3. the synthetic identification case of tests/test_fit.py (4 manoeuvres, 8 s
   at 20 Hz, 7 aircraft parameters): wall time of a cold fit (the process's
   first, compilation included; measured first) and of a warm one (same
   shapes, new noise).

  python benchmarks/fit_throughput.py [--quick] [--no-forward]

writes benchmarks/results/fit_throughput.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import jaxflight as jf
from jaxflight.core.compilation import compiler_options
from jaxflight.identification import fit_parameters as fp
from jaxflight.identification import fit_segments as fs
from jaxflight.identification import fitting as ft
from jaxflight.identification import manoeuvres as mn
from jaxflight.identification import records as rc
from jaxflight.cli.fit import DEMO_GROUPS, demo_truth

OUT = Path(__file__).parent / "results" / "fit_throughput.json"


def timed(fn, *args, repeat=3):
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(repeat):
        jax.block_until_ready(fn(*args))
    return first, (time.perf_counter() - t0) / repeat


def gradient_throughput(ac, records, steps):
    """jax.grad of a squared-output loss through vmapped rollouts: (compile s, run s, evals/s, record-steps/s)."""
    R = len(records)
    u = jnp.stack([jnp.asarray(r.controls_array()[:steps]) for r in records])  # (R, T, 5)
    target = jnp.stack([jnp.stack([jnp.asarray(r.outputs[c][1:steps + 1]) for c in ("airspeed", "pitch", "q")], -1)
                        for r in records])
    trim = jf.trim(ac, 45.0, 1000.0)
    s0 = trim.state

    def loss(theta):
        a = ac.replace(tables=ac.tables.replace(cl=ac.tables.cl * theta[0]), element_mass=ac.element_mass * theta[1])
        a = a.with_mass_properties()

        def one(u_r, y_r):
            ctl = jf.Controls(*(u_r[:, i] for i in range(5)))
            _, traj = jf.rollout(a, s0, ctl, 0.05, steps, integrator="euler")
            roll, pitch, _ = jf.euler_from_quaternion(traj.quaternion)
            speed = jnp.linalg.norm(traj.velocity, axis=-1)
            y = jnp.stack([speed, pitch, -traj.angular_velocity[:, 1]], -1)
            return jnp.sum((y - y_r) ** 2)

        return jnp.sum(jax.vmap(one)(u, target))

    g = jax.jit(jax.grad(loss), compiler_options=compiler_options())
    theta = jnp.array([1.0, 1.0])
    first, run = timed(g, theta)
    return dict(records=R, steps=steps, compile_plus_first_s=first, run_s=run, gradient_evals_per_s=1.0 / run,
                record_steps_per_s=R * steps / run)


def normal_equation_throughput(ac, records, jacobian):
    """Time one evaluation of the fit's normal equations (all segments) with the given Jacobian."""
    free = fp.parse_free("cl_scale,cd_scale,mass,cg")
    blocks = fp.make_blocks(ac, free, DEMO_GROUPS, {"cd_scale": 0.2}, {},
                             ("neutral",))
    kinds, st = [], 0
    for b in blocks:
        kinds.append((b.kind, st, st + len(b.labels)))
        st += len(b.labels)
    channels = tuple(c for c in rc.OUTPUT_CHANNELS if c in records[0].outputs)
    cfg = fs.FitConfig(tuple(kinds), channels, 40, 2, "euler", fp.ballast_index(ac), st, jacobian)
    data_np, _ = fs.segments(records, channels, 40, {})
    S = data_np["dt"].shape[0]
    cat = lambda f: np.concatenate([getattr(b, f) for b in blocks])  # noqa: E731
    pdata = dict(nominal=jnp.asarray(cat("nominal")), scale=jnp.asarray(cat("scale")),
                 prior_w=jnp.asarray(cat("scale") / cat("prior_sigma")),
                 basis={b.kind: jnp.asarray(b.basis) for b in blocks if b.basis is not None},
                 state_scale=jnp.asarray(ft.STATE_SCALE), cont_sigma=jnp.asarray(ft.CONTINUITY_SIGMA),
                 state_prior_w=jnp.asarray(ft.STATE_SCALE / ft.STATE_PRIOR_SIGMA))
    data = {k: jnp.asarray(v) for k, v in data_np.items()}
    x = jnp.asarray(np.random.default_rng(0).normal(0, 0.1, st + 10 * S))
    # a jit of its own, so that its compile time is measured even after the fits compiled the same program
    normal_equations = jax.jit(fs.normal_equations_impl, static_argnames=("cfg",), compiler_options=compiler_options())
    fn = lambda x: normal_equations(x, data, pdata, ac, jf.ISA(), jnp.asarray(1.0), jnp.asarray(False),  # noqa
                                    cfg=cfg)
    first, run = timed(fn, x)
    ev = fn(x)
    steps = S * 40 * 2
    return dict(jacobian=jacobian, segments=S, free_variables=st + 10 * S, aircraft_parameters=st,
                compile_plus_first_s=first, run_s=run, evaluations_per_s=1.0 / run,
                segment_steps_per_s=steps / run), ev


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller gradient benchmark")
    ap.add_argument("--no-forward", action="store_true", help="skip the (slow to compile) jax.jacfwd variant")
    args = ap.parse_args()
    out = {"machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
           "jax": jax.__version__, "backend": jax.default_backend(), "dtype": "float64"}
    with jax.enable_x64(True):
        ac = jf.bourg()
        truth = demo_truth(ac)
        t0 = time.perf_counter()
        records, _ = mn.synthetic_records(ac, truth, groups=DEMO_GROUPS, seed=0)
        out["make_records_s"] = time.perf_counter() - t0
        # the synthetic fits first, so that the first one is cold (nothing below has compiled its program)
        fits = []
        for seed in (0, 1):
            recs = records if seed == 0 else mn.synthetic_records(ac, truth, groups=DEMO_GROUPS, seed=seed)[0]
            res = ft.fit(ac, recs, free="cl_scale,cd_scale,mass,cg", groups=DEMO_GROUPS, priors={"cd_scale": 0.2},
                         adam_steps=10, finish_steps=40, progress=False)
            errors = {k: res.params[k] - truth[k] for k in truth}
            fits.append(dict(seed=seed, wall_s=res.seconds, iterations=len(res.loss_history),
                             converged=res.converged, chi2_per_dof=res.chi2 / res.dof,
                             errors=errors, z_scores={k: errors[k] / res.std[k] for k in truth}))
            print(f"fit seed {seed}: {res.seconds:.1f} s, {len(res.loss_history)} iterations")
        out["synthetic_fit"] = {"cold": fits[0], "warm": fits[1],
                                "note": "cold: the process's first fit (run before anything else compiles the "
                                        "fit's program), compilation included; warm: same shapes, new noise"}
        out["gradient"] = [gradient_throughput(ac, records, steps) for steps in ((40,) if args.quick else (40, 160))]
        print("gradient:", out["gradient"])
        central, ev_c = normal_equation_throughput(ac, records, "central")
        out["normal_equations"] = [central]
        print("normal equations (central):", central)
        if not args.no_forward:
            forward, ev_f = normal_equation_throughput(ac, records, "forward")
            out["normal_equations"].append(forward)
            rel_a = float(jnp.max(jnp.abs(ev_c["a"] - ev_f["a"])) / jnp.max(jnp.abs(ev_f["a"])))
            rel_g = float(jnp.linalg.norm(ev_c["g"] - ev_f["g"]) / jnp.linalg.norm(ev_f["g"]))
            out["central_vs_forward"] = {"max_rel_diff_JTJ": rel_a, "rel_diff_JTr": rel_g}
            print("normal equations (forward):", forward, out["central_vs_forward"])
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(out, indent=2))
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
