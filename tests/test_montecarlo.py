"""Monte Carlo: scenario files, determinism across chunk sizes and device counts, lane isolation,
SIGKILL + resume, streamed statistics against the per-lane values, events, the CLI."""

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import jax
import numpy as np
import pytest
from conftest import CLASSIC_EMITTERS
from tolerances import F32_IDENTITY, F32_SHORT_CHAIN, F32_STD_REORDERED_RTOL, F64_IDENTITY, FOUR_DECIMALS_ATOL

import jaxflight as jf
from jaxflight import montecarlo as mc
from jaxflight.analysis.trim_cache import level_trim
from jaxflight.montecarlo.stats import Moments, histogram_quantiles, wilson_interval

ROOT = Path(__file__).resolve().parent.parent

# The level-trim pitch [deg] of the scenario's plane at its mean airspeed and altitude (computed,
# never typed: it moves whenever the plane does).
TRIM_PITCH_DEG = math.degrees(level_trim(jf.bourg(), 55.0, 40.5).pitch)

# A short, low scenario: every feature on (dispersions, autopilot, wind, gust, low-altitude
# Dryden turbulence), and low, nose-down starts so that some lanes hit the ground within 2 s.
SMALL_TOML = """
name = "small"
aircraft = "bourg"
[simulation]
duration = 2.0
dt = 0.01
record_interval = 0.5
[initial]
altitude = { dist = "uniform", low = 1.0, high = 80.0 }
airspeed = { dist = "normal", mean = 55.0, std = 3.0, low = 45.0, high = 65.0 }
pitch_deg = { dist = "normal", mean = TRIM_PITCH, std = 6.0, low = -20.0, high = 15.0 }
flight_path_angle_deg = { dist = "normal", mean = -4.0, std = 6.0 }
roll_deg = { dist = "normal", mean = 0.0, std = 10.0 }
heading_deg = { dist = "uniform", low = -180.0, high = 180.0 }
[dispersions]
mass_scale = { dist = "normal", mean = 1.0, std = 0.05, low = 0.8, high = 1.2 }
cg_shift_x = { dist = "normal", mean = 0.0, std = 0.05 }
inertia_scale = { dist = "uniform", low = 0.9, high = 1.1 }
[[dispersions.elements]]
elements = "all"
cl_scale = { dist = "normal", mean = 1.0, std = 0.05 }
incidence_deg = { dist = "normal", mean = 0.0, std = 0.2 }
[controls]
mode = "autopilot"
[environment.wind]
speed = { dist = "uniform", low = 0.0, high = 10.0 }
from_heading_deg = { dist = "uniform", low = -180.0, high = 180.0 }
[environment.gust]
amplitude = 5.0
start = { dist = "uniform", low = 0.0, high = 1.0 }
duration = 1.0
[environment.turbulence]
severity = "moderate"
[events]
load_factor = { action = "flag", min = 0.0, max = 2.0 }
[outputs]
names = ["altitude", "airspeed", "pitch_deg", "load_factor", "max_load_factor"]
bins = 128
sample_lanes = 8
[outputs.ranges]
altitude = [0.0, 200.0]
""".replace("TRIM_PITCH", f"{TRIM_PITCH_DEG:.6f}")
N = 300
SEED = 11
#: The same scenario with the autopilot at 50 Hz and the Dryden coefficients at 10 Hz (held over 2 and 10 steps).
HELD_TOML = SMALL_TOML.replace('mode = "autopilot"\n', 'mode = "autopilot"\n[controls.autopilot]\ncontrol_rate = 50.0\n') \
    .replace("[environment.turbulence]\n", "[environment.turbulence]\ncoefficient_rate = 10.0\n")


@pytest.fixture(scope="module")
def small():
    return mc.scenario_from_toml(SMALL_TOML, source="small.toml")


@pytest.fixture(scope="module")
def run_a(small):
    """1 device, chunks of 128 (3 chunks), per-lane finals kept."""
    return mc.run(small, N, SEED, chunk_size=128, devices=jax.devices()[:1], keep_final=True)


@pytest.fixture(scope="module")
def run_b(small):
    """1 device, one chunk of 384 lanes."""
    return mc.run(small, N, SEED, chunk_size=384, devices=jax.devices()[:1], keep_final=True)


def _assert_same_lanes(a, b):
    for k in a.finals:
        np.testing.assert_array_equal(a.finals[k], b.finals[k], err_msg=k)


# ---------------------------------------------------------------------------------------------- scenarios


def test_default_scenario_file_round_trips():
    s = mc.default_scenario()
    assert s.controls.mode == "autopilot" and s.environment.turbulence.model == "dryden"
    again = mc.scenario_from_toml(s.to_toml(), base_dir=s.base_dir)
    assert again == s and again.fingerprint() == s.fingerprint()
    assert mc.Scenario().validate() == mc.Scenario()


BAD = [
    ("[simulation]\ndt = -0.01", "simulation.dt"),
    ("[simulation]\nrecord_interval = 0.015", "simulation.record_interval"),
    ("[simulation]\nintegrator = \"rk5\"", "simulation.integrator"),
    ("[initial]\naltitude = { dist = \"normal\", mean = 1000.0, std = -3.0 }", "initial.altitude.std"),
    ("[initial]\naltitude = { dist = \"gauss\", mean = 1.0 }", "initial.altitude.dist"),
    ("[initial]\nairspeed = { dist = \"uniform\", low = -5.0, high = 5.0 }", "initial.airspeed"),
    ("[initial]\naltitude = \"high\"", "initial.altitude"),
    ("[controls]\nmode = \"fly\"", "controls.mode"),
    ("[controls.autopilot]\nk_altitud = 1.0", "controls.autopilot.k_altitud"),
    ("[[dispersions.elements]]\nelements = [\"wing\"]", "dispersions.elements[0].elements"),
    ("[outputs]\nnames = [\"altitude\", \"speed\"]", "outputs.names[1]"),
    ("[environment.turbulence]\nseverity = \"extreme\"", "environment.turbulence.severity"),
    ("[environment.turbulence]\ncoefficient_rate = 30.0", "environment.turbulence.coefficient_rate"),
    ("[environment.turbulence]\nmodel = \"none\"\ncoefficient_rate = 10.0", "environment.turbulence.coefficient_rate"),
    ("[controls.autopilot]\ncontrol_rate = 30.0", "controls.autopilot.control_rate"),
    ("[events.nonfinite]\naction = \"flag\"", "events.nonfinite.action"),
    ("[events.load_factor]\nmin = 3.0\nmax = 2.0", "events.load_factor.max"),
    ("bogus = 1", "bogus"),
    ("aircraft = \"no/such/plane.toml\"\n[[dispersions.elements]]\nelements = \"all\"", "aircraft"),
    ("this is [not toml", "<file>"),
]


@pytest.mark.parametrize("text, field", BAD)
def test_bad_scenarios_name_the_field(text, field):
    with pytest.raises(mc.ScenarioError) as err:
        mc.scenario_from_toml(text, source="bad.toml")
    assert err.value.field == field
    assert "bad.toml" in str(err.value) and field in str(err.value)


def test_dataclass_scenarios_are_validated_too():
    bad = mc.Scenario(simulation=mc.Simulation(integrator="rk5"))
    with pytest.raises(mc.ScenarioError, match="simulation.integrator"):
        bad.validate()


# ---------------------------------------------------------------------------------------------- statistics


def test_wilson_interval_known_values():
    lo, hi = wilson_interval(np.array([0, 5, 10]), 10)
    # 95 %: 0/10 -> [0, z^2/(n + z^2)]; 5/10 -> 0.5 -+ 0.2634 (Newcombe 1998, table I)
    np.testing.assert_allclose(lo, [0.0, 0.2366, 0.7225], atol=FOUR_DECIMALS_ATOL)
    np.testing.assert_allclose(hi, [0.2775, 0.7634, 1.0], atol=FOUR_DECIMALS_ATOL)


def test_moments_merged_over_chunks_match_numpy():
    rng = np.random.default_rng(0)
    x = rng.normal(3.0, 2.0, size=(10000, 2)).astype(np.float32)
    lo, hi, bins = np.array([-5.0, -5.0]), np.array([11.0, 11.0]), 64
    mom = Moments((), 2, bins, lo, hi)
    for part in np.array_split(x, 7):
        idx = np.clip(np.floor((part - lo) / ((hi - lo) / bins)), -1, bins).astype(int) + 1
        hist = np.stack([np.bincount(idx[:, j], minlength=bins + 2) for j in range(2)])
        mom.add(len(part), [len(part)] * 2, part.mean(0), ((part - part.mean(0)) ** 2).sum(0), part.min(0),
                part.max(0), hist)
    np.testing.assert_allclose(mom.average, x.astype(np.float64).mean(0), rtol=F32_IDENTITY)
    np.testing.assert_allclose(mom.std, x.astype(np.float64).std(0, ddof=1), rtol=F32_SHORT_CHAIN)
    q = mom.quantiles([0.05, 0.5, 0.95])
    width = (hi - lo) / bins
    np.testing.assert_allclose(q, np.quantile(x, [0.05, 0.5, 0.95], axis=0).T, atol=width[0])


def test_histogram_quantiles_uniform_exact():
    # a flat histogram: quantiles interpolate exactly
    hist = np.zeros(12)
    hist[1:11] = 100
    q = histogram_quantiles(hist, 0.0, 10.0, 0.0, 10.0, [0.1, 0.25, 0.5, 1.0])
    np.testing.assert_allclose(q, [1.0, 2.5, 5.0, 10.0], atol=F64_IDENTITY)


# ---------------------------------------------------------------------------------------------- runs


#: Per-lane outputs that are integers (events, first-event steps, status, lane ids): always exact.
LANE_INTEGERS = ("lane", "events", "first_event_time", "status")
#: The suite's classic XLA:CPU emitters (conftest.py, a compile-time speedup) vectorise the fused
#: Monte Carlo step differently for different batch sizes, and a few float32 lane values differ
#: by a few ulp (seen: 15 of 1500 values, at most 3.8e-6 absolute). XLA's default codegen, what
#: users run, gives bitwise-identical lanes: ``test_bitwise_across_layouts_with_default_codegen``.
CLASSIC_FLOAT_TOL = dict(rtol=F32_SHORT_CHAIN, atol=F32_SHORT_CHAIN)


def test_identical_across_chunk_sizes(run_a, run_b):
    assert run_a.timing["chunks"] == 3 and run_b.timing["chunks"] == 1
    if not CLASSIC_EMITTERS:
        _assert_same_lanes(run_a, run_b)
        np.testing.assert_array_equal(run_a.record["hist"], run_b.record["hist"])
        np.testing.assert_array_equal(run_a.sample, run_b.sample)
        for k in ("min", "max"):
            np.testing.assert_array_equal(run_a.record[k], run_b.record[k])
    else:
        for k in run_a.finals:
            if k in LANE_INTEGERS:
                np.testing.assert_array_equal(run_a.finals[k], run_b.finals[k], err_msg=k)
            else:
                np.testing.assert_allclose(run_a.finals[k], run_b.finals[k], err_msg=k, **CLASSIC_FLOAT_TOL)
        np.testing.assert_allclose(run_a.sample, run_b.sample, **CLASSIC_FLOAT_TOL)
    np.testing.assert_array_equal(run_a.event_counts_time, run_b.event_counts_time)
    np.testing.assert_array_equal(run_a.record["count"], run_b.record["count"])
    # moments: same lanes, another summation order
    np.testing.assert_allclose(run_a.record["mean"], run_b.record["mean"], rtol=F32_IDENTITY if not CLASSIC_EMITTERS else F32_SHORT_CHAIN)
    np.testing.assert_allclose(run_a.record["std"], run_b.record["std"], rtol=F32_STD_REORDERED_RTOL, atol=F32_SHORT_CHAIN)


def test_statistics_agree_with_lane_values(run_a, small):
    f = run_a.finals
    assert len(f["lane"]) == N and np.array_equal(f["lane"], np.arange(N))
    obs = f["obs"].astype(np.float64)
    np.testing.assert_allclose(run_a.final["mean"], obs.mean(0), rtol=F32_SHORT_CHAIN, atol=F32_SHORT_CHAIN)
    np.testing.assert_allclose(run_a.final["std"], obs.std(0, ddof=1), rtol=F32_STD_REORDERED_RTOL, atol=F32_SHORT_CHAIN)
    np.testing.assert_array_equal(run_a.final["min"], obs.min(0))
    width = np.diff(run_a.ranges, axis=1)[:, 0] / run_a.bins
    inside = (obs >= run_a.ranges[:, 0]) & (obs < run_a.ranges[:, 1])
    for j in range(obs.shape[1]):
        if inside[:, j].all():
            np.testing.assert_allclose(run_a.final["quantiles"][j], np.quantile(obs[:, j], run_a.quantile_levels),
                                       atol=width[j] + 1e-6)
    for j, name in enumerate(run_a.event_names):
        assert run_a.event_counts[j] == np.count_nonzero(f["events"] & (1 << j))
    # lanes still flying at the end: neither stopped nor unhealthy
    stopped = (f["events"] & (mc.EVENT_BITS["ground"] | mc.EVENT_BITS["nonfinite"])) != 0
    assert run_a.record["count"][-1] == np.count_nonzero(~stopped)
    # the sample is lanes 0..S-1 at every record: its last column is those lanes' final outputs
    s = run_a.sample
    assert s.shape == (8, small.simulation.steps // small.simulation.record_every, obs.shape[1])
    np.testing.assert_array_equal(s[:, -1], f["obs"][:8])


def test_ground_contact_stops_the_lane(run_a, small):
    f = run_a.finals
    ground = (f["events"] & mc.EVENT_BITS["ground"]) != 0
    assert 5 < ground.sum() < N // 2, "the scenario should put some lanes into the ground"
    z = f["state"][:, 2]
    vz = f["state"][:, 5]
    # frozen at the first state found below ground: within one step's descent of it
    assert np.all(z[ground] < 0.0) and np.all(z[ground] > vz[ground] * small.simulation.dt - 1e-3)
    assert np.all(z[~ground] > 0.0)
    t = f["first_event_time"][:, 0]
    assert np.all(np.isfinite(t[ground])) and np.all(np.isnan(t[~ground]))
    assert np.all((t[ground] >= 0.0) & (t[ground] < small.simulation.duration))
    rate = run_a.event_rate[0]
    lo, hi = run_a.event_ci[0]
    assert lo < rate < hi
    # the cumulative event count never decreases and ends at the final count
    c = run_a.event_counts_time[:, 0]
    assert np.all(np.diff(c) >= 0) and c[-1] == run_a.event_counts[0]


def test_a_nan_lane_is_flagged_and_isolated(run_a, small):
    bad = 37
    poisoned = mc.run(small, N, SEED, chunk_size=128, devices=jax.devices()[:1], keep_final=True,
                      inject_nan=([bad], 0.7))
    f, g = poisoned.finals, run_a.finals
    assert f["status"][bad] & 1  # STATUS_NONFINITE
    assert f["events"][bad] & mc.EVENT_BITS["nonfinite"]
    np.testing.assert_allclose(f["first_event_time"][bad, 3], 0.5)  # the record that diverged starts at 0.5 s
    assert np.all(np.isfinite(f["state"][bad]))  # frozen at its last finite state
    others = np.arange(N) != bad
    for k in f:
        np.testing.assert_array_equal(f[k][others], g[k][others], err_msg=k)
    assert poisoned.event_counts[3] == 1 and poisoned.status_counts["nonfinite"] == 1
    assert np.all(np.isfinite(poisoned.final["mean"]))


def test_checkpoint_of_another_run_is_refused(small, tmp_path):
    mc.run(small, N, SEED, chunk_size=128, devices=jax.devices()[:1], checkpoint_dir=tmp_path)
    with pytest.raises(ValueError, match="key_data"):
        mc.run(small, N, SEED + 1, chunk_size=128, devices=jax.devices()[:1], checkpoint_dir=tmp_path)
    # the same run resumes from the finished checkpoint without simulating anything
    again = mc.run(small, N, SEED, chunk_size=128, devices=jax.devices()[:1], checkpoint_dir=tmp_path)
    assert again.timing["resumed_chunks"] == 3 and again.timing["aircraft_steps"] == 0


# ---------------------------------------------------------------------------------------------- subprocesses

LAYOUTS_CHILD = textwrap.dedent("""
    import json, sys
    import numpy as np
    import jax
    from jaxflight import montecarlo as mc
    scn = mc.scenario_from_toml(open(sys.argv[1]).read())
    held = mc.scenario_from_toml(open(sys.argv[2]).read())
    assert held.controls.control_every(0.01) == 2 and held.environment.turbulence.coefficient_every(0.01) == 10
    runs = {{"1x128": (scn, dict(chunk_size=128, devices=jax.devices()[:1])),
             "1x384": (scn, dict(chunk_size=384, devices=jax.devices()[:1])),
             "2x512": (scn, dict(chunk_size=512, devices=jax.devices()[:2])),
             "held 1x128": (held, dict(chunk_size=128, devices=jax.devices()[:1])),
             "held 2x512": (held, dict(chunk_size=512, devices=jax.devices()[:2]))}}
    out = {{}}
    for name, (s, kw) in runs.items():
        r = mc.run(s, {n}, {seed}, keep_final=True, **kw)
        out[name] = {{**{{f"lane_{{k}}": v for k, v in r.finals.items()}}, "record_hist": r.record["hist"],
                     "event_counts": r.event_counts, "sample": r.sample, "chunks": r.timing["chunks"],
                     "devices": r.timing["devices"]}}
    ref = out["1x128"]
    def differ(a, b):
        a, b = np.asarray(a), np.asarray(b)
        same = (a == b) | (np.isnan(a) & np.isnan(b)) if a.dtype.kind == "f" else a == b
        return int(np.sum(~same))
    report = {{}}
    for name, base in (("1x384", "1x128"), ("2x512", "1x128"), ("held 2x512", "held 1x128")):
        report[name] = {{k: differ(out[name][k], v) for k, v in out[base].items() if k not in ("chunks", "devices")}}
        report[name]["chunks"], report[name]["devices"] = out[name]["chunks"], out[name]["devices"]
    # the holds do change the flight (against every step, same lanes)
    held_vs_every = differ(out["held 1x128"]["lane_state"], ref["lane_state"])
    print("RESULT " + json.dumps({{"report": report, "held_vs_every_step": held_vs_every}}))
""")

CHILD = textwrap.dedent("""
    import json, sys, time
    import numpy as np
    import jax
    from jaxflight import montecarlo as mc
    scn = mc.scenario_from_toml(open(sys.argv[1]).read())
    out, chunk, ckpt, slow = sys.argv[2], int(sys.argv[3]), sys.argv[4], float(sys.argv[5])
    progress = (lambda done, total, steps: time.sleep(slow)) if slow > 0 else False
    r = mc.run(scn, {n}, {seed}, chunk_size=chunk, keep_final=True, progress=progress,
               checkpoint_dir=None if ckpt == "-" else ckpt)
    arrays = r.arrays()
    np.savez(out, **{{k: v for k, v in arrays.items() if v.dtype != object}})
    print(json.dumps(dict(r.timing, device_count=jax.device_count())))
""")


def _child_env(tmp_path, devices=None):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    flags = " ".join(f for f in env.get("XLA_FLAGS", "").split() if "device_count" not in f)
    if devices:
        flags += f" --xla_force_host_platform_device_count={devices}"
    env["XLA_FLAGS"] = flags.strip()
    env["JAX_COMPILATION_CACHE_DIR"] = str(tmp_path / "xla_cache")
    env["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
    return env


def _child_files(tmp_path, n=N):
    script = tmp_path / "child.py"
    script.write_text(CHILD.format(n=n, seed=SEED))
    scn = tmp_path / "small.toml"
    scn.write_text(SMALL_TOML)
    return script, scn


@pytest.fixture(scope="module", autouse=True)
def layouts_child(tmp_path_factory):
    """Start the layout runs at module start (they compile on the other core while this one works).

    One process with two host devices and XLA's default codegen (the suite's classic-emitter
    flag removed: what users run) flies the small scenario as chunks of 128 and 384 lanes on
    one device and chunks of 512 over two devices, and counts the values that differ.
    """
    tmp = tmp_path_factory.mktemp("layouts")
    script = tmp / "layouts.py"
    script.write_text(LAYOUTS_CHILD.format(n=N, seed=SEED))
    scn = tmp / "small.toml"
    scn.write_text(SMALL_TOML)
    held = tmp / "held.toml"
    held.write_text(HELD_TOML)
    env = _child_env(tmp, devices=2)
    env["XLA_FLAGS"] = " ".join(f for f in env["XLA_FLAGS"].split() if "xla_cpu_use_fusion_emitters" not in f)
    proc = subprocess.Popen([sys.executable, str(script), str(scn), str(held)], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    yield proc
    if proc.poll() is None:
        proc.kill()
        proc.wait()


#: XLA 0.12 compiles the two-device (SPMD-partitioned) chunk with other fusions than the
#: one-device one, and a few float32 per-lane values come out 1 ulp apart; JAX 0.10.2 and
#: 0.11.2 gave bitwise-identical lanes (checked with both). Integer outputs stay exact.
XLA_BITWISE_ACROSS_DEVICE_COUNTS = tuple(int(x) for x in jax.__version__.split(".")[:2]) < (0, 12)
LANE_FLOATS = ("lane_state", "lane_obs", "sample")


def test_bitwise_across_layouts_with_default_codegen(layouts_child):
    """Chunk sizes and device counts change nothing: lane i depends only on (key, i); also with the
    autopilot at a lower rate and the Dryden coefficients held (their updates follow the global step)."""
    stdout, stderr = layouts_child.communicate(timeout=1200)
    assert layouts_child.returncode == 0, stderr[-3000:]
    result = json.loads(next(x for x in stdout.splitlines() if x.startswith("RESULT "))[len("RESULT "):])
    report = result["report"]
    assert report["1x384"]["chunks"] == 1 and report["2x512"]["devices"] == 2 and report["held 2x512"]["devices"] == 2
    assert result["held_vs_every_step"] > 0
    for name, counts in report.items():
        for key, mismatches in counts.items():
            if key in ("chunks", "devices"):
                continue
            if name.endswith("2x512") and key in LANE_FLOATS and not XLA_BITWISE_ACROSS_DEVICE_COUNTS:
                assert mismatches <= 0.01 * N * 13, (name, key, mismatches)  # 1-ulp differences, see above
            else:
                assert mismatches == 0, (name, key, mismatches)


def test_sigkill_and_resume_is_bitwise_identical(run_a, tmp_path):
    n = 128 * 12  # 12 chunks
    script, scn = _child_files(tmp_path, n=n)
    ckpt = tmp_path / "ckpt"
    out = tmp_path / "resumed.npz"
    cmd = [sys.executable, str(script), str(scn), str(out), "128", str(ckpt), "0.4"]
    env = _child_env(tmp_path)
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    meta = ckpt / "checkpoint.json"
    deadline = time.time() + 240
    done = 0
    while time.time() < deadline and proc.poll() is None:
        if meta.exists():
            try:
                done = json.loads(meta.read_text())["chunks_done"]
            except (ValueError, KeyError):
                done = 0
            if done >= 2:
                break
        time.sleep(0.02)
    assert proc.poll() is None, "the child finished before it could be killed"
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL and not out.exists()

    proc = subprocess.run(cmd[:-1] + ["0"], env=env, capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    timing = json.loads(proc.stdout.strip().splitlines()[-1])
    assert 2 <= timing["resumed_chunks"] < 12

    small = mc.scenario_from_toml(SMALL_TOML)
    ref = mc.run(small, n, SEED, chunk_size=128, devices=jax.devices()[:1], keep_final=True).arrays()
    with np.load(out, allow_pickle=False) as z:
        assert set(z.files) == {k for k, v in ref.items() if v.dtype != object}
        for k in z.files:
            np.testing.assert_array_equal(z[k], ref[k], err_msg=k)


# ---------------------------------------------------------------------------------------------- CLI


def test_cli_writes_results_and_plots(tmp_path, capsys, monkeypatch):
    from jaxflight import cli

    monkeypatch.setenv("JAXFLIGHT_COMPILATION_CACHE", "off")
    monkeypatch.setenv("XLA_FLAGS", os.environ.get("XLA_FLAGS", ""))
    path = tmp_path / "small.toml"
    path.write_text(SMALL_TOML)
    out = tmp_path / "out"
    code = cli.main(["montecarlo", str(path), "--n", str(N), "--seed", str(SEED), "--out", str(out),
                     "--chunk-size", "128", "--devices", "1", "--quiet"])
    assert code == 0
    text = capsys.readouterr().out
    assert "altitude" in text and "95% low" in text and "aircraft-steps/s" in text
    for name in ("results.npz", "summary.json", "scenario.toml", "envelopes.png", "outcomes.png", "events.png"):
        assert (out / name).stat().st_size > 0, name
    with np.load(out / "results.npz", allow_pickle=False) as z:
        assert z["record_mean"].shape == (4, 5) and z["event_counts"].shape == (4,)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n"] == N and set(summary["events"]) == {"ground", "stall", "load_factor", "nonfinite"}
    assert mc.scenario_from_toml((out / "scenario.toml").read_text()) == mc.scenario_from_toml(SMALL_TOML)

    bad = tmp_path / "bad.toml"
    bad.write_text("[initial]\naltitude = { dist = \"normal\", mean = 1.0, std = -1.0 }\n")
    assert cli.main(["montecarlo", str(bad), "--out", str(tmp_path / "x"), "--devices", "1"]) == 2
    err = capsys.readouterr().err
    assert "initial.altitude.std" in err and "bad.toml" in err


def test_layout_is_bounded_for_ten_million_aircraft():
    layout = mc.choose_layout(10_000_000, 2, None)
    assert layout.chunk == 8192  # memory per chunk does not grow with N
    assert mc.choose_layout(300, 1, None).chunk == 384


@pytest.mark.parametrize("integrator", ["euler", "semi_implicit", "rk4"])
def test_every_integrator_traces(small, integrator):
    # tracing only (no compile): every integrator plugs into the lane step (RK4 runs its stages in
    # a lax.scan, so its loads diagnostics come from their own evaluation, see engine._SCANNED_STAGES)
    from jaxflight.montecarlo.engine import ChunkLayout, LaneModel, chunk_kernel, make_mesh

    scn = small.replace(simulation=mc.Simulation(duration=1.0, dt=0.01, integrator=integrator,
                                                 record_interval=0.5))
    fn = chunk_kernel(LaneModel(scn), ChunkLayout(128, 1), make_mesh(jax.devices()[:1]), 4)
    out = jax.eval_shape(fn, jax.random.key(0), np.int32(0), np.int32(128), np.zeros(5, np.float32))
    assert out["state"].shape == (128, 13) and out["rec_hist"].shape == (2, 5, 130)
