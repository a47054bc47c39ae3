"""The benchmark suite: every implementation of the same flight model, side by side, in one run.

    python -m benchmarks            # full size (about 15 min on a quiet 2-core CPU, mostly the
                                    # reverse-mode compiles)
    python -m benchmarks --quick    # reduced: fewer N and cases, no gradient section (about 3 min)
    jaxflight bench [--quick]       # the same, from anywhere inside a checkout

Writes ``benchmarks/results/<machine>-<date>.json`` and a PNG of throughput against N beside it
(``--out`` to choose), and prints a markdown table (``python -m benchmarks report FILE`` prints
it again; ``--readme`` writes it into README.md). See benchmarks/README.md for what is measured.

Implementations (all in this process; XLA flags are set by ``benchmarks/__main__.py`` before
JAX is imported: 512-bit vectors and one XLA host device per core, the batch sharded over them):
  jaxflight   ``jit(vmap(rollout))``, Euler and RK4, float32 and float64 (step_throughput.py's case)
  numpy       benchmarks/numpy_reference.py, float64 (vectorised over aircraft, one core)
  c           benchmarks/c_reference/, gcc -O3 -march=native -fopenmp (OpenMP over aircraft)
  c-fastmath  the same plus -ffast-math
  jsbsim      JSBSim (PyPI) stepping its c172x, one FGFDMExec per aircraft in a Python loop: a
              different, far richer model (engine, propeller, ground reactions, FCS), shown as
              what users would otherwise pick, not as the same computation.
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

import numpy as np

from . import timing

HERE = Path(__file__).resolve().parent
RESULTS_DIR = HERE / "results"
DT = 0.01  # [s], as step_throughput.py
CONTROLS = {"throttle": 0.55, "elevator": -0.05}

FULL_N = (1, 16, 256, 4096, 16384, 65536, 262144, 1_000_000)
QUICK_N = (1, 256, 16384, 1_000_000)
KINDS = [("float32", "euler"), ("float32", "rk4"), ("float64", "euler"), ("float64", "rk4")]
IMPLS = ("jaxflight", "c", "c-fastmath", "numpy", "jsbsim")
SECTIONS = ("step", "memory", "gradient", "trim", "montecarlo", "roofline", "first_call")


# --------------------------------------------------------------------------------------------
# Cases


def _cases(quick: bool):
    """[(impl, dtype, integrator, N)] of the step-throughput section."""
    ns = QUICK_N if quick else FULL_N
    out = []
    for dtype, integ in KINDS:
        for n in ns:
            if quick and dtype == "float64" and (integ == "rk4" or n > 16384):
                continue
            out.append(("jaxflight", dtype, integ, n))
    for variant in ("c", "c-fastmath"):
        for dtype, integ in KINDS:
            for n in ns:
                if quick and variant == "c-fastmath" and dtype == "float64":
                    continue
                out.append((variant, dtype, integ, n))
    for integ in ("euler", "rk4"):
        for n in ns:
            if n > (16384 if quick else 1_000_000) or (quick and integ == "rk4" and n > 256):
                continue
            out.append(("numpy", "float64", integ, n))
    # Interleave: every implementation of one (dtype, integrator, N) is timed back to back, so that
    # the load other processes put on a shared machine is about the same for the rows compared.
    kind = {k: i for i, k in enumerate(KINDS)}
    out.sort(key=lambda c: (kind[(c[1], c[2])], c[3], IMPLS.index(c[0])))
    for n in ((1, 16) if quick else (1, 16, 256)):
        out.append(("jsbsim", "float64", "jsbsim", n))
    return out


def _jax_sharded(n: int) -> bool:
    import jax

    return jax.device_count() > 1 and n % jax.device_count() == 0


def jax_step_runner(n: int, dtype: str, integrator: str):
    """(call(k), aircraft-steps per unit, info) for jaxflight: step_throughput's compiled case."""
    import jax

    from . import step_throughput as st

    sharded = _jax_sharded(n)
    compiled, init, steps, compile_s = st.build_jax_case(n, dtype, integrator, sharded)
    assert str(init.position.dtype) == dtype, init.position.dtype
    box = {}

    def call(k):
        box["out"] = compiled(init, np.int32(k))
        jax.block_until_ready(box["out"])

    info = dict(compile_s=round(compile_s, 3), steps_per_call=steps, devices=jax.device_count() if sharded else 1)
    mem = _memory_analysis(compiled)
    if mem:
        info["xla_memory_bytes"] = mem

    def finish():
        out = box.get("out")
        return {} if out is None else dict(healthy_fraction=float(np.mean(np.asarray(out.status) == 0)))

    return call, n * steps, info, finish


def _memory_analysis(compiled) -> dict:
    try:
        m = compiled.memory_analysis()
    except Exception:  # noqa: BLE001 - not every backend implements it
        return {}
    if m is None:
        return {}
    keys = ("argument_size_in_bytes", "output_size_in_bytes", "alias_size_in_bytes", "temp_size_in_bytes",
            "generated_code_size_in_bytes")
    return {k.replace("_size_in_bytes", ""): int(getattr(m, k)) for k in keys if hasattr(m, k)}


def initial_states(n: int):
    """The suite's initial states (step_throughput's: near-level flight, assorted altitudes and speeds)."""
    import jaxflight as jf

    from . import step_throughput as st

    return jf.initial_state(**st._initial_states(n))


def c_step_runner(n: int, dtype: str, integrator: str, variant: str = "c"):
    """(call(k), aircraft-steps per unit, info) for the C reference: k chunks of ``steps`` steps from y0."""
    import jaxflight as jf

    from . import c_ref
    from . import step_throughput as st

    t0 = time.perf_counter()
    lib = c_ref.build(variant)
    build_s = time.perf_counter() - t0
    params = c_ref.pack(jf.bourg())
    y0 = c_ref.state_rows(initial_states(n), np.float32 if dtype == "float32" else np.float64)
    y = y0.copy()
    steps = st._steps_per_call(n, dtype, integrator)

    def call(k):
        for _ in range(k):  # restart from y0 each chunk: long flights would leave the envelope
            np.copyto(y, y0)
            lib.rollout(params, CONTROLS, y, steps, DT, integrator)

    def finish():
        return dict(healthy_fraction=float(np.mean(np.all(np.isfinite(y), axis=0))))

    return call, n * steps, dict(flags=" ".join(lib.flags), build_or_load_s=round(build_s, 3), steps_per_call=steps,
                                 threads=os.environ.get("OMP_NUM_THREADS", str(os.cpu_count()))), finish


def numpy_step_runner(n: int, dtype: str, integrator: str):
    import jaxflight as jf

    from . import numpy_reference as ref

    model = ref.model_from_aircraft(jf.bourg())
    s = initial_states(n)
    y0 = ref.state_from_arrays(s.position, s.velocity, s.quaternion, s.angular_velocity)
    box = {}

    def call(k):
        box["y"] = ref.rollout(model, y0, CONTROLS, DT, k, integrator)

    def finish():
        return dict(healthy_fraction=float(np.mean(np.all(np.isfinite(np.concatenate(box["y"])), axis=0))))

    return call, n, dict(note="float64 only"), finish


def jsbsim_runner(n: int, dtype: str, integrator: str):
    """n trimmed c172x FGFDMExec instances (fit_jsbsim.py's trimmed start), each stepped by ``run()``."""
    from . import fit_jsbsim as fj

    import contextlib

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp, contextlib.chdir(tmp):  # c172x's output file lands here
        fdms = [fj._trimmed() for _ in range(n)]
    for f in fdms:
        f.disable_output()  # no CSV output while timing
    create_s = time.perf_counter() - t0

    def call(k):
        for _ in range(k):
            for f in fdms:
                f.run()

    import jsbsim

    return call, n, dict(aircraft="c172x", dt=fdms[0].get_delta_t(), jsbsim=jsbsim.__version__,
                         create_s_per_instance=round(create_s / n, 4),
                         note="different, richer model (engine, propeller, ground reactions, FCS)"), lambda: {}


def jsbsim_available() -> bool:
    try:
        import jsbsim  # noqa: F401
    except ImportError:
        return False
    return True


RUNNERS = {"jaxflight": jax_step_runner, "numpy": numpy_step_runner, "jsbsim": jsbsim_runner,
           "c": lambda n, d, i: c_step_runner(n, d, i, "c"),
           "c-fastmath": lambda n, d, i: c_step_runner(n, d, i, "c-fastmath")}


def measure_step(impl: str, dtype: str, integrator: str, n: int, target_s: float = 0.2, repeats: int = 5) -> dict:
    """One row of the step section: best of ``repeats`` timings of about ``target_s`` each."""
    call, work, info, finish = RUNNERS[impl](n, dtype, integrator)
    r = timing.best_rate(call, work, target_s=target_s, repeats=repeats)
    row = dict(impl=impl, dtype=dtype, integrator=integrator, N=n, steps_per_s=r["rate"], calls=r["calls"],
               seconds=r["seconds"], load_average_1min=timing.load_average()[:1])
    row.update(info)
    row.update(finish())
    return row


# --------------------------------------------------------------------------------------------
# Other sections


def state_bytes_per_aircraft(dtype: str) -> int:
    """13 state components in ``dtype`` plus the int32 status code."""
    return 13 * np.dtype(dtype).itemsize + 4


def gradient_section(n: int, steps: int = 1000, rounds: int = 3) -> list:
    """Reverse- and forward-mode derivatives through a ``steps``-step rollout against the forward pass
    (float32, Euler and RK4, every checkpoint policy; ``gradient_throughput.measure``): compile time,
    time per evaluation, ratio to the forward time, XLA temp bytes per aircraft."""
    from . import gradient_throughput

    return gradient_throughput.measure(n, steps, rounds=rounds, log=lambda *a, **k: print("  ", *a, **k))


def _script(name: str, args: list, timeout: float) -> dict:
    """Run benchmarks/<name>.py with ``--out`` a temp file (its own flags and process); its JSON."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.json"
        cmd = [sys.executable, str(HERE / f"{name}.py"), *args, "--out", str(out)]
        env = dict(os.environ)
        env.pop("XLA_FLAGS", None)  # the script sets its own
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
        if proc.returncode:
            return dict(error=f"{' '.join(cmd[1:])} exited {proc.returncode}: {proc.stderr.strip()[-1500:]}")
        res = json.loads(out.read_text())
        res["wall_s"] = round(time.perf_counter() - t0, 1)
        res["command"] = "python " + " ".join(str(Path(c).relative_to(HERE.parent)) if c.startswith(str(HERE)) else c
                                              for c in cmd[1:-2])
        return res


def trim_section(quick: bool) -> dict:
    return _script("trim_throughput", ["--quick"] if quick else ["--repeats", "3"], timeout=900)


def first_call_section(quick: bool) -> dict:
    """The first call of ``jit(vmap(rollout))`` (RK4, and Euler unless quick), N = 16384, 60 steps: trace,
    lower, compile and first run, each integrator in a fresh process (benchmarks/first_call.py)."""
    return _script("first_call", ["--integrators", "rk4" if quick else "rk4,euler"], timeout=900)


def montecarlo_section(quick: bool) -> dict:
    args = ["--max-n", "1e4" if quick else "1e5", "--overhead-n", "1e4", "--repeats", "1"]
    return _script("montecarlo_scaling", args, timeout=900)


# --------------------------------------------------------------------------------------------
# Roofline


def flops_per_step(integrator: str, aircraft=None) -> dict:
    """Floating-point operations per aircraft-step of the C reference, counted by hand from
    benchmarks/c_reference/jf_model.h (adds, multiplies, divides, square roots: 1 each; an FMA
    is 2; compares, selects, min/max, abs and negation: 0), and its libm calls apart.

    Per element with area (all 8 of the seed's plane: the fuselage has a drag area): local
    velocity 12, v.n and v.c 10, angle to degrees 1, table 5 per
    ramp (knots - 1 ramps), flat-plate blend 26, drag/lift/force/moment 60 (= 109 + 5 ramps) and
    one atan2. Per derivative also: rotation matrix 36, body velocity 15, ISA and thrust 22 (2 exp,
    2 log), accelerations, quaternion rate, Euler's equations 85. Euler adds 26 + 13
    (renormalisation); RK4 is 4 derivatives + 195 + 13.
    """
    import jaxflight as jf

    from . import numpy_reference as ref

    model = ref.model_from_aircraft(aircraft if aircraft is not None else jf.bourg())
    elements = [t for t, a in zip(model.tables, model.area) if a != 0.0]
    per_element = sum(109 + 5 * (len(t.alpha) - 1) for t in elements)
    deriv = 36 + 15 + 22 + per_element + 85
    libm = len(elements) + 4  # atan2 per element; exp, log twice (ISA pressure, thrust lapse)
    if integrator == "euler":
        flops, calls = deriv + 26 + 13, libm
    else:
        flops, calls = 4 * deriv + 3 * 13 * 4 + 13 * 3 + 13, 4 * libm
    return dict(flops=flops, libm_calls=calls, elements_with_area=len(elements), method="hand count of the C source")


def xla_flops_per_step(n: int = 1024) -> dict:
    """XLA's own count (``compiled.cost_analysis()``) for one vmapped ``jf.step``, per aircraft."""
    import jax

    import jaxflight as jf

    aircraft = jf.bourg()
    init = initial_states(n)
    controls = jf.Controls(throttle=CONTROLS["throttle"], elevator=CONTROLS["elevator"])
    out = {}
    for integ in ("euler", "rk4"):
        fn = jax.jit(jax.vmap(lambda s, integ=integ: jf.step(aircraft, s, controls, DT, integrator=integ)))
        ca = fn.lower(init).compile().cost_analysis()
        ca = ca[0] if isinstance(ca, list) else ca
        out[integ] = dict(flops=float(ca.get("flops", 0.0)) / n,
                          transcendentals=float(ca.get("transcendentals", 0.0)) / n)
    return out


def nominal_peak(info: dict) -> dict:
    """Peak from /proc/cpuinfo and a stated assumption: logical CPUs x MHz x 2 FMA units x lanes x 2.

    Assumes two 512-bit FMA units per core (Xeon Scalable Gold/Platinum) and every logical CPU a
    core; if the logical CPUs are hyperthread siblings (as the measured peak suggests on this
    project's VM), the true figure is half of this.
    """
    mhz = info.get("cpu_mhz") or 0.0
    lanes = 16 if "avx512f" in info.get("cpu_isa", []) else 8
    base = info.get("cores", 1) * mhz * 1e6 * 2 * 2
    return dict(f32=base * lanes, f64=base * lanes / 2, assumption="logical CPUs x cpu MHz x 2 FMA units x "
                f"{lanes} float32 lanes x 2 FLOPs")


def roofline(step_rows: list, peak: dict, counts: dict) -> list:
    """Achieved FLOP/s (hand count x steps/s) and the fraction of the measured FMA peak, per row."""
    out = []
    for r in step_rows:
        if r["impl"] == "jsbsim" or "steps_per_s" not in r:
            continue
        f = counts[r["integrator"]]["flops"]
        pk = peak.get("f32" if r["dtype"] == "float32" else "f64")
        achieved = f * r["steps_per_s"]
        out.append(dict(impl=r["impl"], dtype=r["dtype"], integrator=r["integrator"], N=r["N"],
                        gflops=achieved / 1e9, fraction_of_peak=achieved / pk if pk else None))
    return out


# --------------------------------------------------------------------------------------------
# Driver


def _progress(i: int, total: int, t0: float, text: str) -> None:
    el = time.time() - t0
    eta = el / max(i, 1) * (total - i)
    print(f"  [{i:>3d}/{total}] {el:5.0f} s (eta {eta:4.0f} s)  {text}", flush=True)


def _row_text(r: dict) -> str:
    if "error" in r:
        return f"{r['impl']:10s} {r['dtype']} {r['integrator']:6s} N={r['N']:<8d} ERROR {r['error']}"
    extra = f", compile {r['compile_s']:.1f} s" if "compile_s" in r else ""
    return (f"{r['impl']:10s} {r['dtype']} {r['integrator']:6s} N={r['N']:<8d} "
            f"{r['steps_per_s'] / 1e6:9.3f} M aircraft-steps/s{extra}")


def run_suite(quick: bool, sections=SECTIONS, impls=IMPLS, out: Path | None = None, plot: bool = True) -> Path:
    import jax
    import jaxlib

    from . import c_ref, report

    info = timing.machine_info()
    info.update(jax=jax.__version__, jaxlib=jaxlib.__version__, devices=jax.device_count(),
                device_kind=jax.devices()[0].device_kind, suite="quick" if quick else "full",
                command="python -m benchmarks" + (" --quick" if quick else ""))
    print(f"{info['cpu_model']}, {info['cores']} cores, jax {info['jax']} ({info['devices']} host devices), "
          f"load {info['load_average_start']}", flush=True)
    t_start = time.time()
    res: dict = {}
    print("peak: FMA loop (benchmarks/c_reference/peak.c)", flush=True)
    info["peak_flops"] = c_ref.peak_flops()
    pk = info["peak_flops"]
    print(f"  float32 {pk['f32'] / 1e9:.0f} GFLOP/s, float64 {pk['f64'] / 1e9:.0f} GFLOP/s")

    if "step" in sections:
        cases = [c for c in _cases(quick) if c[0] in impls]
        if "jsbsim" in impls and not jsbsim_available():
            print("  jsbsim not installed (pip install -e '.[bench]'): its rows are skipped")
            cases = [c for c in cases if c[0] != "jsbsim"]
        print(f"step throughput: {len(cases)} cases", flush=True)
        rows = []
        for i, (impl, dtype, integ, n) in enumerate(cases, 1):
            try:
                row = measure_step(impl, dtype, integ, n, *((0.1, 3) if quick else (0.2, 5)))
            except Exception as err:  # noqa: BLE001 - report, carry on
                row = dict(impl=impl, dtype=dtype, integrator=integ, N=n, error=f"{type(err).__name__}: {err}")
            rows.append(row)
            _progress(i, len(cases), t_start, _row_text(row))
        res["step"] = rows

    if "memory" in sections and "step" in res:
        mem = []
        for r in res["step"]:
            if r["impl"] in ("jaxflight", "c", "numpy") and "error" not in r:
                m = dict(impl=r["impl"], dtype=r["dtype"], integrator=r["integrator"], N=r["N"],
                         state_bytes_per_aircraft=state_bytes_per_aircraft(r["dtype"]) if r["impl"] != "c"
                         else 13 * np.dtype(r["dtype"]).itemsize)
                if "xla_memory_bytes" in r:
                    x = r["xla_memory_bytes"]
                    m["xla_bytes_per_aircraft"] = (x.get("argument", 0) + x.get("output", 0) - x.get("alias", 0)
                                                   + x.get("temp", 0)) / r["N"]
                    m["xla_temp_bytes_per_aircraft"] = x.get("temp", 0) / r["N"]
                mem.append(m)
        import resource

        res["memory"] = dict(per_case=mem, peak_rss_bytes_process=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
                             * 1024)

    if "gradient" in sections:
        print("gradient through a 1000-step rollout (reverse and forward mode, against the forward pass)", flush=True)
        res["gradient"] = gradient_section(n=256)

    if "roofline" in sections:
        counts = {i: flops_per_step(i) for i in ("euler", "rk4")}
        try:
            xla = xla_flops_per_step()
        except Exception as err:  # noqa: BLE001
            xla = dict(error=str(err))
        res["roofline"] = dict(flops_per_step=counts, xla_cost_analysis_per_step=xla, peak_flops=info["peak_flops"],
                               nominal_peak_flops=nominal_peak(info),
                               xla_note="XLA counts a lax.scan body once: its RK4 figure is one stage plus the "
                                        "update; it also counts jaxflight's health checks and polynomial atan2",
                               peak_method="measured: benchmarks/c_reference/peak.c, 16 independent 512-bit FMA "
                                           "chains per OpenMP thread, best of 5",
                               rows=roofline(res.get("step", []), info["peak_flops"], counts))

    if "trim" in sections:
        print("trim (benchmarks/trim_throughput.py, own process)", flush=True)
        res["trim"] = trim_section(quick)
        print(f"  {report.trim_text(res['trim'])}", flush=True)
    if "montecarlo" in sections:
        print("Monte Carlo (benchmarks/montecarlo_scaling.py, own process)", flush=True)
        res["montecarlo"] = montecarlo_section(quick)
        print(f"  {report.montecarlo_text(res['montecarlo'])}", flush=True)

    if "first_call" in sections:
        print("first call of jit(vmap(rollout)), N = 16384, 60 steps (benchmarks/first_call.py, own processes)",
              flush=True)
        res["first_call"] = fc = first_call_section(quick)
        for r in fc.get("results", []):
            print(f"  {r['integrator']}: {r['first_call_s']:.2f} s (trace {r['trace_s']:.2f}, lower {r['lower_s']:.2f},"
                  f" compile {r['compile_s']:.2f}, first run {r['first_run_s']:.2f})", flush=True)
        if "error" in fc:
            print(f"  {fc['error']}", flush=True)

    info.update(load_average_end=timing.load_average(), wall_s=round(time.time() - t_start, 1))
    doc = dict(machine=info, results=res)
    if out is None:
        out = RESULTS_DIR / f"{timing.machine_slug(info)}-{info['date'][:10]}{'-quick' if quick else ''}.json"
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=1) + "\n")
    if plot and "step" in res:
        png = report.plot(doc, out.with_suffix(".png"))
        print(f"plot -> {png}")
    print()
    print(report.markdown(doc))
    print(f"\n{info['wall_s']:.0f} s -> {out}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.split("\n\n")[0],
                                 epilog="subcommands: 'gate' (the CI benchmark gate), 'report FILE' (tables), "
                                        "'gpu' (the GPU run, see gpu.sh)")
    ap.add_argument("--quick", action="store_true", help="reduced suite (about 3 minutes), no gradient section")
    ap.add_argument("--full", action="store_true", help="full suite (the default)")
    ap.add_argument("--sections", default=",".join(SECTIONS), help="comma-separated subset of: " + ", ".join(SECTIONS))
    ap.add_argument("--impls", default=",".join(IMPLS), help="comma-separated subset of: " + ", ".join(IMPLS))
    ap.add_argument("--out", help="results JSON (default benchmarks/results/<machine>-<date>.json)")
    ap.add_argument("--no-plot", action="store_true")
    args = ap.parse_args(argv)
    if args.quick and args.full:
        ap.error("--quick and --full exclude each other")
    sections = [s for s in args.sections.split(",") if s]
    impls = [s for s in args.impls.split(",") if s]
    bad = sorted(set(sections) - set(SECTIONS)) + sorted(set(impls) - set(IMPLS))
    if bad:
        ap.error(f"unknown names {bad}; sections: {', '.join(SECTIONS)}; impls: {', '.join(IMPLS)}")
    if args.quick and args.sections == ",".join(SECTIONS):
        sections.remove("gradient")
    run_suite(args.quick, sections, impls, Path(args.out) if args.out else None, plot=not args.no_plot)
    return 0
