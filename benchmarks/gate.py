"""The CI benchmark gate: jaxflight's throughput relative to the C reference, against a baseline.

    python -m benchmarks gate                      # check against benchmarks/results/ci_baseline.json
    python -m benchmarks gate --record             # measure and write the baseline (on the CI machine)

Second check (``OVERHEAD_PARTS``): the rate of a per-lane dispersed fleet and of the Monte Carlo
kernel on the default scenario over the bare step's (``core_overhead.py``), each against the
baseline's ratio with the same rule. Third check (``check_gradient``): the rate of the reverse-mode
gradient through a 1000-step float32 Euler rollout (N = 256, the default checkpoint policy) over
the forward pass's (``gradient_throughput.py``), same rule.

What is measured: aircraft-steps/s of jaxflight (float32, Euler, N = 16384, step_throughput.py's
compiled case, batch sharded over the XLA host devices) and of the plain-C reference
(benchmarks/c_reference/, same model, same N, dtype and integrator, OpenMP over all cores),
timed in alternation over several rounds in one process; each side's best round counts. Only
the ratio jaxflight / C is compared, never absolute times, so a slower or busier machine than
the baseline's moves both sides together. The gate fails when the ratio falls below
``threshold`` (70 %) of the baseline's; a failing first measurement is repeated once with twice
the rounds before the gate fails, so one burst of foreign load does not fail CI.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from . import timing

BASELINE = Path(__file__).resolve().parent / "results" / "ci_baseline.json"
N, DTYPE, INTEGRATOR = 16384, "float32", "euler"
THRESHOLD = 0.7


def interleaved_rates(calls: dict, rounds: int = 5, target_s: float = 0.15) -> dict:
    """{name: [rate per round]} for ``calls = {name: (call, work)}``, timed in turn in every round.

    ``call(k)`` does k units of ``work`` and blocks until done; each is sized once to about
    ``target_s`` per timing. Timing all of them in every round exposes them to the same load.
    """
    ks = {name: timing.size_calls(call, target_s) for name, (call, _) in calls.items()}
    rates: dict = {name: [] for name in calls}
    for _ in range(rounds):
        for name, (call, work) in calls.items():
            rates[name].append(work * ks[name] / timing.time_call(call, ks[name]))
    return rates


def interleaved_ratio(call_a, work_a: float, call_b, work_b: float, rounds: int = 5, target_s: float = 0.15) -> dict:
    """Best rate of A over best rate of B, their timings interleaved A, B, A, B, ... over ``rounds``."""
    r = interleaved_rates({"a": (call_a, work_a), "b": (call_b, work_b)}, rounds, target_s)
    return dict(ratio=max(r["a"]) / max(r["b"]), rate_a=max(r["a"]), rate_b=max(r["b"]), rates_a=r["a"],
                rates_b=r["b"], rounds=rounds)


def check(ratio: float, baseline_ratio: float, threshold: float = THRESHOLD,
          name: str = "jaxflight / C") -> tuple[bool, str]:
    """(passed, message): passed when ratio >= threshold * baseline_ratio; ``name`` says which ratio."""
    if not (baseline_ratio > 0):
        raise ValueError(f"baseline ratio must be positive, got {baseline_ratio!r}")
    rel = ratio / baseline_ratio
    ok = rel >= threshold
    msg = (f"{name} = {ratio:.3f}, baseline {baseline_ratio:.3f}: {100 * rel:.0f} % of the baseline "
           f"({'>=' if ok else '<'} {100 * threshold:.0f} %) -> {'PASS' if ok else 'FAIL'}")
    return ok, msg


_RUNNERS: dict = {}  # compiled once per process (the second measurement and the tests reuse them)


def check_with_retry(measure_ratio, baseline_ratio: float, threshold: float = THRESHOLD, rounds: int = 5,
                     log=print, name: str = "jaxflight / C") -> tuple[bool, str]:
    """``check`` on ``measure_ratio(rounds)``; when that fails, once more on ``measure_ratio(2 * rounds)``.

    A real regression fails both; a burst of foreign load during the first measurement rarely
    lasts through the second, longer one.
    """
    ok, msg = check(measure_ratio(rounds), baseline_ratio, threshold, name)
    log(f"gate: {msg}")
    if not ok:
        log("gate: below the threshold; measuring again with twice the rounds")
        ok, msg = check(measure_ratio(2 * rounds), baseline_ratio, threshold, name)
        log(f"gate (second measurement): {msg}")
    return ok, msg


def measure(rounds: int = 5, n: int = N) -> dict:
    """The gate's measurement: jaxflight and C at ``n``, float32 Euler, interleaved."""
    from . import suite

    t0 = time.perf_counter()
    if n not in _RUNNERS:
        _RUNNERS[n] = (suite.jax_step_runner(n, DTYPE, INTEGRATOR), suite.c_step_runner(n, DTYPE, INTEGRATOR, "c"))
    (jcall, jwork, jinfo, _), (ccall, cwork, cinfo, _) = _RUNNERS[n]
    setup_s = time.perf_counter() - t0
    r = interleaved_ratio(jcall, jwork, ccall, cwork, rounds=rounds)
    import jax

    return dict(ratio=r["ratio"], jaxflight_steps_per_s=r["rate_a"], c_steps_per_s=r["rate_b"],
                jaxflight_rates=r["rates_a"], c_rates=r["rates_b"], rounds=rounds, N=n, dtype=DTYPE,
                integrator=INTEGRATOR, jax_devices=jinfo["devices"], jax_compile_s=jinfo["compile_s"],
                c_flags=cinfo["flags"], setup_s=round(setup_s, 2), jax=jax.__version__,
                xla_flags=timing.machine_info()["xla_flags"], load_average=timing.load_average())


#: Feature-over-bare-step ratios the gate also holds (``core_overhead.py``, same N, dtype, integrator).
OVERHEAD_PARTS = ("dispersed", "montecarlo")
_OVERHEAD: dict = {}


def measure_overhead(rounds: int = 5, n: int = N) -> dict:
    """{part: rate of the part / rate of the bare step}, timed interleaved (``core_overhead.build``)."""
    from . import core_overhead

    if n not in _OVERHEAD:
        _OVERHEAD[n] = core_overhead.build(n, OVERHEAD_PARTS)[0]
    rates = interleaved_rates(_OVERHEAD[n], rounds=rounds)
    best = {k: max(v) for k, v in rates.items()}
    return {k: best[k] / best["bare"] for k in OVERHEAD_PARTS}


def check_overhead(baseline: dict, threshold: float, rounds: int, log=print) -> bool:
    """Each of ``OVERHEAD_PARTS``' ratio to the bare step >= threshold x the baseline's (one retry)."""
    ok_all = True
    for part in OVERHEAD_PARTS:
        if part not in baseline:
            log(f"gate: no baseline for {part} / bare; skipped (record one with --record)")
            continue

        def ratio(r, part=part):
            value = measure_overhead(r)[part]
            log(f"gate: {part} / bare step = {value:.3f} (baseline {baseline[part]:.3f})")
            return value

        ok, _ = check_with_retry(ratio, baseline[part], threshold, rounds, log=log, name=f"{part} / bare step")
        ok_all &= ok
    return ok_all


#: what the gate checks: the step against C, the overhead parts, the gradient.
CHECKS = ("step", "overhead", "gradient")
#: the gradient check's case (``gradient_throughput.build_cases``).
GRADIENT_N, GRADIENT_STEPS, GRADIENT_CASE = 256, 1000, "grad[step]"
_GRADIENT: dict = {}


def measure_gradient(rounds: int = 5) -> float:
    """Rate of the gradient case over the forward pass's (evaluations/s over evaluations/s), interleaved."""
    import jax

    from . import gradient_throughput

    if not _GRADIENT:
        cases = gradient_throughput.build_cases(GRADIENT_N, GRADIENT_STEPS, "euler", policies=("step",), jvp=False)
        for name, (fn, args) in cases.items():
            compiled = jax.jit(fn).lower(*args).compile()

            def call(k, compiled=compiled, args=args):
                for _ in range(k):
                    out = compiled(*args)
                jax.block_until_ready(out)

            _GRADIENT[name] = (call, 1.0)
    rates = interleaved_rates(_GRADIENT, rounds=rounds, target_s=0.3)
    return max(rates[GRADIENT_CASE]) / max(rates["forward"])


def check_gradient(baseline: float | None, threshold: float, rounds: int, log=print) -> bool:
    """Gradient / forward rate >= threshold x the baseline's (one retry); True when no baseline is recorded."""
    if baseline is None:
        log("gate: no baseline for gradient / forward; skipped (record one with --record)")
        return True

    def ratio(r):
        value = measure_gradient(r)
        log(f"gate: gradient / forward = {value:.3f} ({1 / value:.2f}x the forward time; baseline {baseline:.3f})")
        return value

    return check_with_retry(ratio, baseline, threshold, rounds, log=log, name="gradient / forward")[0]


def reference_is_native(log=print) -> bool:
    """False (and says which loops, on stderr) when gcc left any per-lane loop of the C reference scalar."""
    from . import c_ref

    report = c_ref.vector_report()
    try:
        c_ref.require_vectorized(report)
    except RuntimeError as err:
        print(f"gate: refusing to compare: {err}", file=sys.stderr)
        return False
    widths = sorted({r["vector_bytes"] for r in report["loops"]})
    log(f"gate: C reference native: {len(report['loops'])} per-lane loops vectorised ({'/'.join(map(str, widths))}"
        f"-byte vectors; {report['flags']})")
    return True


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks gate", description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline", type=Path, default=BASELINE, help="baseline JSON (default: %(default)s)")
    ap.add_argument("--record", action="store_true", help="measure and write the baseline instead of checking")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds (best of; default 5)")
    ap.add_argument("--threshold", type=float, default=None, help="fraction of the baseline ratio (default 0.7)")
    ap.add_argument("--checks", default=",".join(CHECKS),
                    help="comma list of the checks to run (or record): %(default)s")
    args = ap.parse_args(argv)
    checks = [c.strip() for c in args.checks.split(",") if c.strip()]
    unknown = sorted(set(checks) - set(CHECKS))
    if unknown or "step" not in checks:
        ap.error(f"--checks {args.checks!r}: use a comma list of {', '.join(CHECKS)} including 'step'")
    t0 = time.perf_counter()
    if not reference_is_native():
        return 2
    first = {}

    def measure_ratio(rounds):
        m = measure(rounds)
        first.setdefault("m", m)
        print(f"gate: jaxflight {m['jaxflight_steps_per_s'] / 1e6:.2f} M, C {m['c_steps_per_s'] / 1e6:.2f} M "
              f"aircraft-steps/s (N = {m['N']}, {m['dtype']}, {m['integrator']}, best of {m['rounds']} "
              f"interleaved); ratio {m['ratio']:.3f}; load {m['load_average']}", flush=True)
        return m["ratio"]

    if args.record:
        measure_ratio(args.rounds)
        m = first["m"]
        if "overhead" in checks:
            m["overhead"] = measure_overhead(args.rounds)
            print(f"gate: feature / bare step: {m['overhead']}")
        if "gradient" in checks:
            m["gradient"] = measure_gradient(args.rounds)
            print(f"gate: gradient / forward: {m['gradient']:.3f}")
        info = timing.machine_info()
        m.update(threshold=THRESHOLD if args.threshold is None else args.threshold, cpu_model=info["cpu_model"],
                 cores=info["cores"], date=info["date"], command="python -m benchmarks gate --record",
                 wall_s=round(time.perf_counter() - t0, 1))
        args.baseline.parent.mkdir(parents=True, exist_ok=True)
        args.baseline.write_text(json.dumps(m, indent=1) + "\n")
        print(f"baseline written: {args.baseline}")
        return 0
    if not args.baseline.exists():
        print(f"gate: no baseline file {args.baseline}; record one with python -m benchmarks gate --record",
              file=sys.stderr)
        return 2
    base = json.loads(args.baseline.read_text())
    threshold = args.threshold if args.threshold is not None else base.get("threshold", THRESHOLD)
    ok, _ = check_with_retry(measure_ratio, base["ratio"], threshold, args.rounds)
    if ok:  # a failed step gate is a failure already; the overhead check would only add minutes
        if "overhead" in checks:
            ok = check_overhead(base.get("overhead", {}), threshold, args.rounds)
        if "gradient" in checks:
            ok = check_gradient(base.get("gradient"), threshold, args.rounds) and ok
    print(f"gate: {time.perf_counter() - t0:.0f} s")
    return 0 if ok else 1
