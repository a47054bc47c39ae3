"""The CI benchmark gate (benchmarks/gate.py), the README's generated benchmark block, ``jaxflight bench``.

The gate compares ratios (jaxflight / C reference, measured in one run), never absolute times.
"Would fail on a 2x slowdown" is shown twice: on synthetic numbers, and by measuring a
deliberately doubled jaxflight workload (each timed call does twice the steps it reports)
against the C reference on this machine, next to an honest measurement that passes.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from benchmarks import gate, report, suite  # noqa: E402

from jaxflight.cli import bench as cli_bench  # noqa: E402


def test_check_synthetic():
    assert gate.check(1.0, 1.0)[0]
    assert gate.check(0.75, 1.0)[0]
    assert not gate.check(0.69, 1.0)[0]
    ok, msg = gate.check(0.5, 1.0)  # a 2x slowdown of jaxflight
    assert not ok and "FAIL" in msg
    assert not gate.check(1.2, 2.5)[0] and gate.check(2.5, 2.5)[0]
    with pytest.raises(ValueError):
        gate.check(1.0, 0.0)
    assert gate.check(0.2, 0.19, name="gradient / forward")[1].startswith("gradient / forward = 0.200")


def test_gate_fails_on_a_doubled_step_and_passes_without():
    """jaxflight timed three ways in the same interleaved rounds as the C reference: as the baseline,
    again as an honest re-measurement, and with every timed call doing twice the steps it reports."""
    n = 4096
    jcall, jwork, _, _ = suite.jax_step_runner(n, "float32", "euler")
    ccall, cwork, _, _ = suite.c_step_runner(n, "float32", "euler", "c")
    rates = gate.interleaved_rates({"baseline": (jcall, jwork), "honest": (jcall, jwork),
                                    "doubled": (lambda k: jcall(2 * k), jwork), "c": (ccall, cwork)},
                                   rounds=5, target_s=0.05)
    ratio = {k: max(v) / max(rates["c"]) for k, v in rates.items()}
    ok, msg = gate.check(ratio["doubled"], ratio["baseline"])
    assert not ok, msg
    ok, msg = gate.check(ratio["honest"], ratio["baseline"])
    assert ok, msg


def test_gate_command_records_and_checks(tmp_path, capsys):
    base = tmp_path / "baseline.json"
    # the step check only (the overhead and gradient checks compile a Monte Carlo kernel and a
    # gradient: minutes under the suite's compiler flags; their rule is tested on its own below)
    assert gate.main(["--record", "--baseline", str(base), "--rounds", "2", "--checks", "step"]) == 0
    doc = json.loads(base.read_text())
    assert doc["ratio"] > 0 and doc["N"] == 16384 and doc["dtype"] == "float32" and doc["threshold"] == 0.7
    assert "overhead" not in doc and "gradient" not in doc
    assert gate.main(["--baseline", str(base), "--rounds", "2", "--checks", "step"]) == 0
    doc["ratio"] *= 3.0  # as if jaxflight had been 3x faster relative to C when the baseline was taken
    base.write_text(json.dumps(doc))
    assert gate.main(["--baseline", str(base), "--rounds", "1", "--checks", "step"]) == 1
    assert "FAIL" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        gate.main(["--baseline", str(base), "--checks", "step,speed"])


def test_gradient_check_fails_on_a_slower_gradient_and_retries_once(monkeypatch):
    """check_gradient's rule on given measurements: a gradient that became 2x slower relative to the
    forward pass fails (after its one retry); an honest one passes; no baseline is a skip, not a pass."""
    calls = []

    def measured(value):
        def measure(rounds):
            calls.append(rounds)
            return value
        return measure

    monkeypatch.setattr(gate, "measure_gradient", measured(0.19 / 2))
    assert not gate.check_gradient(0.19, 0.7, rounds=3, log=lambda *a: None)
    assert calls == [3, 6]
    monkeypatch.setattr(gate, "measure_gradient", measured(0.18))
    assert gate.check_gradient(0.19, 0.7, rounds=3, log=lambda *a: None)
    lines = []
    assert gate.check_gradient(None, 0.7, rounds=3, log=lines.append) and "skipped" in lines[0]


def test_committed_baseline_holds_every_check():
    doc = json.loads(gate.BASELINE.read_text())
    assert set(doc["overhead"]) == set(gate.OVERHEAD_PARTS) and 0 < doc["gradient"] < 1


def test_committed_baseline_is_a_ratio_for_the_gate_case():
    doc = json.loads(gate.BASELINE.read_text())
    assert doc["N"] == gate.N and doc["dtype"] == gate.DTYPE and doc["integrator"] == gate.INTEGRATOR
    assert doc["ratio"] == pytest.approx(doc["jaxflight_steps_per_s"] / doc["c_steps_per_s"])


def test_readme_block_is_generated_from_the_committed_results():
    path = report.readme_results_file()
    assert path is not None, "README.md has no generated benchmark block"
    doc = json.loads(path.read_text())
    png = path.with_suffix(".png")
    assert png.exists(), f"{png} (the README's plot) is not there"
    rel = lambda p: p.resolve().relative_to(REPO).as_posix()  # noqa: E731
    block = report.readme_block(doc, rel(path), rel(png))
    assert block in (REPO / "README.md").read_text(), \
        f"README's benchmark block is stale: run python -m benchmarks report {rel(path)} --readme"


def test_report_tables_from_a_synthetic_result(tmp_path):
    rows = [dict(impl=i, dtype="float32", integrator="euler", N=n, steps_per_s=r * n) for i, r in
            (("jaxflight", 2e3), ("c", 1e3)) for n in (1, 16384)]
    doc = dict(machine=dict(cpu_model="cpu", cores=2, date="2026-01-01T00:00:00", load_average_start=[0.1]),
               results=dict(step=rows))
    md = report.markdown(doc)
    assert "| jaxflight | float32 | euler |" in md and "| 2.00 |" in md  # jaxflight / C at 16384
    png = report.plot(doc, tmp_path / "x.png")
    assert png.stat().st_size > 1000


def test_bench_command_finds_the_checkout_or_says_why_not(tmp_path, monkeypatch, capsys):
    assert cli_bench.find_checkout([REPO / "tests"]) == REPO
    assert cli_bench.find_checkout([tmp_path]) is None
    monkeypatch.setattr(cli_bench, "find_checkout", lambda starts=None: None)
    from jaxflight import cli

    assert cli.main(["bench", "--quick"]) == 2
    err = capsys.readouterr().err
    assert "source checkout" in err and "python -m benchmarks" in err


def test_flop_count_and_state_size():
    f = suite.flops_per_step("euler")
    assert f["elements_with_area"] == 8 and 1000 < f["flops"] < 2000  # the fuselage has a drag area
    assert suite.flops_per_step("rk4")["flops"] > 4 * f["flops"] - 200
    assert suite.state_bytes_per_aircraft("float32") == 56


def test_gpu_script_smoke_on_cpu(tmp_path):
    """benchmarks/gpu.sh end to end on the CPU at tiny sizes (the GPU run itself needs a GPU)."""
    import os
    import subprocess

    out = tmp_path / "gpu.json"
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    env.pop("XLA_FLAGS", None)
    proc = subprocess.run(["bash", str(REPO / "benchmarks" / "gpu.sh"), "--smoke", "--out", str(out)],
                          capture_output=True, text=True, env=env, timeout=300, check=False)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    doc = json.loads(out.read_text())
    rows = doc["results"]["step"]
    assert {(r["integrator"], r["N"]) for r in rows} == {("euler", 1024), ("euler", 4096), ("rk4", 1024)}
    assert all(r["steps_per_s"] > 0 and r["healthy_fraction"] == 1.0 for r in rows)
    assert doc["machine"]["platform"] == "cpu" and doc["machine"]["command"].endswith("--smoke")
