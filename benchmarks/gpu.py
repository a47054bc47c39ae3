"""The suite's GPU run: jaxflight only, float32, N up to 1.6e7 (``benchmarks/gpu.sh``).

    bash benchmarks/gpu.sh                          # on a GPU machine: < 5 minutes, nothing installed
    JAX_PLATFORMS=cpu bash benchmarks/gpu.sh --smoke  # the same code path on a CPU, tiny sizes (~20 s)

Needs only the repository and a working JAX (gpu.sh puts the checkout on PYTHONPATH; no pip, no
compiler, no JSBSim). Measures aircraft-steps/s of ``jit(vmap(rollout))`` (step_throughput.py's
compiled case, Euler and RK4) against N, compile time, XLA's buffer sizes and the device's peak
memory, then the reverse-mode gradient through a 1000-step rollout with and without
``jax.checkpoint`` (the suite's gradient section) in a child process that is stopped when the
time budget runs out. Each result is written to the JSON as soon as it exists, so a run cut
short still leaves its numbers. Target: 1e9 aircraft-steps/s at N = 1e6 (float32, Euler) on one H100.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from . import timing

HERE = Path(__file__).resolve().parent
FULL_N = (16384, 65536, 262144, 1_000_000, 4_194_304, 16_777_216)
SMOKE_N = (1024, 4096)
TARGET = 1e9  # aircraft-steps/s at N = 1e6, float32, Euler, one H100


def _device_info() -> dict:
    import jax
    import jaxlib

    d = jax.devices()[0]
    return dict(platform=d.platform, device_kind=d.device_kind, device_count=jax.device_count(), jax=jax.__version__,
                jaxlib=jaxlib.__version__)


def _peak_memory() -> int | None:
    import jax

    try:
        stats = jax.devices()[0].memory_stats() or {}
    except Exception:  # noqa: BLE001 - CPU devices have none
        return None
    return stats.get("peak_bytes_in_use")


def _write(path: Path, doc: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1) + "\n")
    os.replace(tmp, path)


def step_rows(ns, integrators, doc: dict, out: Path, deadline: float, target_s: float = 0.3, repeats: int = 5) -> None:
    from . import suite

    for integ in integrators:
        for n in ns:
            if time.time() > deadline:
                doc["skipped"].append(f"step {integ} N={n}: time budget")
                continue
            try:
                call, work, info, finish = suite.jax_step_runner(n, "float32", integ)
                r = timing.best_rate(call, work, target_s=target_s, repeats=repeats)
                row = dict(impl="jaxflight", dtype="float32", integrator=integ, N=n, steps_per_s=r["rate"],
                           calls=r["calls"], seconds=r["seconds"], peak_device_bytes_so_far=_peak_memory(),
                           state_bytes_per_aircraft=suite.state_bytes_per_aircraft("float32"), **info, **finish())
            except Exception as err:  # noqa: BLE001 - out of memory at the largest N, say
                row = dict(impl="jaxflight", dtype="float32", integrator=integ, N=n,
                           error=f"{type(err).__name__}: {str(err)[:500]}")
            doc["results"]["step"].append(row)
            _write(out, doc)
            text = row.get("error") or (f"{row['steps_per_s'] / 1e6:10.1f} M aircraft-steps/s, "
                                        f"compile {row['compile_s']:.1f} s")
            print(f"  float32 {integ:5s} N = {n:>9d}: {text}", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks gpu", description=__doc__.split("\n\n")[0])
    ap.add_argument("--smoke", action="store_true", help="tiny sizes: checks the code path on any platform")
    ap.add_argument("--budget", type=float, default=270.0, help="seconds for the whole run (default 270)")
    ap.add_argument("--out", type=Path, help="results JSON (default benchmarks/results/gpu-<device>-<date>.json; "
                                             "with --smoke a temp file)")
    ap.add_argument("--no-gradient", action="store_true", help="skip the gradient section")
    ap.add_argument("--gradient", action="store_true", help="with --smoke: run the gradient section too (XLA:CPU "
                                                            "takes minutes to compile it)")
    ap.add_argument("--gradient-only", type=int, metavar="N", help=argparse.SUPPRESS)
    ap.add_argument("--gradient-steps", type=int, default=1000, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    t0 = time.time()
    if args.gradient_only:
        from . import suite

        rows = suite.gradient_section(args.gradient_only, steps=args.gradient_steps, repeats=2)
        for r in rows:
            r["peak_device_bytes_so_far"] = _peak_memory()
        print("GRADIENT " + json.dumps(rows), flush=True)
        return 0

    import jax  # noqa: F401 - the platform is chosen here (JAX_PLATFORMS)

    dev = _device_info()
    info = timing.machine_info()
    info.update(dev)
    info.update(command="bash benchmarks/gpu.sh" + (" --smoke" if args.smoke else ""), suite="smoke" if args.smoke
                else "gpu")
    slug = "".join(c if c.isalnum() else "-" for c in dev["device_kind"].lower()).strip("-")
    out = args.out or (Path(tempfile.gettempdir()) / "jaxflight-gpu-smoke.json" if args.smoke
                       else HERE / "results" / f"gpu-{slug}-{info['date'][:10]}.json")
    doc = dict(machine=info, results=dict(step=[], gradient=[]), skipped=[])
    print(f"{dev['device_count']} x {dev['device_kind']} ({dev['platform']}), jax {dev['jax']}; -> {out}", flush=True)
    if dev["platform"] == "cpu" and not args.smoke:
        print("warning: running on CPU (JAX found no GPU); use --smoke for a quick check", flush=True)
    deadline = t0 + args.budget
    ns = SMOKE_N if args.smoke else FULL_N
    timing_args = (0.05, 2) if args.smoke else (0.3, 5)  # target seconds per timing, repeats
    step_rows(ns, ["euler"], doc, out, deadline - 60, *timing_args)
    step_rows(ns[:1] if args.smoke else ns[:4], ["rk4"], doc, out, deadline - 60, *timing_args)

    gradient = not args.no_gradient and (args.gradient or not args.smoke)
    if args.smoke and not gradient:
        doc["skipped"].append("gradient: --smoke skips it unless --gradient (minutes of XLA:CPU compile)")
    if gradient:
        # Without checkpointing the backward pass keeps every step's residuals: about 2.4 MB per
        # aircraft over 1000 steps (XLA:CPU's temp size), so 8192 aircraft need about 19 GB.
        n_grad, steps = (64, 20) if args.smoke else (8192, 1000)
        left = deadline - time.time()
        if left < 30:
            doc["skipped"].append("gradient: time budget")
        else:
            cmd = [sys.executable, "-m", "benchmarks", "gpu", "--gradient-only", str(n_grad),
                   "--gradient-steps", str(steps)]
            try:
                proc = subprocess.run(cmd, capture_output=True, text=True, timeout=left, cwd=HERE.parent)
                lines = [x for x in proc.stdout.splitlines() if x.startswith("GRADIENT ")]
                if lines:
                    doc["results"]["gradient"] = json.loads(lines[-1][len("GRADIENT "):])
                else:
                    doc["skipped"].append(f"gradient: child exited {proc.returncode}: {proc.stderr[-800:]}")
                print(proc.stdout.replace("GRADIENT ", "  rows: ")[-3000:], flush=True)
            except subprocess.TimeoutExpired:
                doc["skipped"].append(f"gradient: not done within the budget ({left:.0f} s)")
    info.update(load_average_end=timing.load_average(), wall_s=round(time.time() - t0, 1))
    euler_1e6 = [r for r in doc["results"]["step"] if r["integrator"] == "euler" and r["N"] == 1_000_000
                 and "steps_per_s" in r]
    if euler_1e6:
        rate = euler_1e6[0]["steps_per_s"]
        doc["target"] = dict(aircraft_steps_per_s=TARGET, N=1_000_000, measured=rate, met=rate >= TARGET)
        print(f"target 1e9 aircraft-steps/s at N = 1e6 (float32, Euler): {rate:.3g} -> "
              f"{'met' if rate >= TARGET else 'not met'}", flush=True)
    _write(out, doc)
    for s in doc["skipped"]:
        print(f"  skipped: {s}")
    print(f"{info['wall_s']:.0f} s -> {out}")
    bad = [r for r in doc["results"]["step"] if "error" in r]
    return 1 if bad or (gradient and not doc["results"]["gradient"]) or not doc["results"]["step"] else 0
