"""The suite compiles with XLA:CPU's classic emitters (see conftest.py); users get XLA's defaults.

This runs the same batched loads and rollouts in a subprocess with the test flag removed and
checks that both compilations agree to their precision, so the code path users run is covered
by the suite's results too.
"""

import json
import os
import subprocess
import sys

import numpy as np
from tolerances import CODEGEN_LOADS_RTOL, CODEGEN_ROLLOUT_RTOL

from jaxflight.core.compilation import xla_has_classic_emitters

LANES, STEPS = 64, 100
LOADS_RTOL, ROLLOUT_RTOL = CODEGEN_LOADS_RTOL, CODEGEN_ROLLOUT_RTOL

_CASE = f"""
import json, sys
import jax, numpy as np
import jaxflight as jf

def case(dtype):
    with jax.enable_x64(dtype == "float64"):
        rng = np.random.default_rng(7)
        state = jf.initial_state(altitude=1000.0 + 100.0 * rng.standard_normal({LANES}),
                                 airspeed=55.0 + 8.0 * rng.standard_normal({LANES}),
                                 pitch=0.1 * rng.standard_normal({LANES}), roll=0.3 * rng.standard_normal({LANES}),
                                 heading=rng.uniform(-3, 3, {LANES}))
        state = state.replace(angular_velocity=0.2 * rng.standard_normal(({LANES}, 3)))
        controls = jf.Controls(throttle=0.5, aileron=0.2, elevator=-0.1, rudder=0.1, flap=0.3)
        ac = jf.bourg()
        out = jax.jit(jax.vmap(lambda s: jf.loads(ac, s, controls)))(state)
        res = {{"force": np.asarray(out.force).tolist(), "moment": np.asarray(out.moment).tolist()}}
        for integrator in ("euler", "rk4"):
            final = jax.jit(jax.vmap(lambda s: jf.rollout(ac, s, controls, 0.01, {STEPS}, integrator=integrator,
                                                          record_every={STEPS})[0]))(state)
            res[integrator] = np.concatenate([np.asarray(final.position), np.asarray(final.velocity),
                                              np.asarray(final.angular_velocity)], -1).tolist()
        return res

print("RESULT " + json.dumps({{d: case(d) for d in ("float32", "float64")}}))
"""


def _start(flags: str) -> subprocess.Popen:
    env = dict(os.environ, XLA_FLAGS=flags, JAX_PLATFORMS="cpu")
    return subprocess.Popen([sys.executable, "-c", _CASE], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def _result(proc: subprocess.Popen) -> dict:
    stdout, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 0, stderr[-3000:]
    line = next(x for x in stdout.splitlines() if x.startswith("RESULT "))
    return json.loads(line[len("RESULT "):])


def _rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def test_default_xla_codegen_matches_the_suites():
    suite_flags = os.environ.get("XLA_FLAGS", "")
    in_force = "xla_cpu_use_fusion_emitters=false" in suite_flags
    assert in_force == xla_has_classic_emitters()  # conftest's choice is in force here
    if not in_force:  # jaxlib >= 0.11: the whole suite already runs XLA's default codegen
        return
    default_flags = " ".join(f for f in suite_flags.split() if "xla_cpu_use_fusion_emitters" not in f)
    # the two compilations run side by side (each compiles on one core: half the wall time on two)
    procs = [_start(default_flags), _start(suite_flags)]
    try:
        default, classic = (_result(p) for p in procs)
    finally:
        for p in procs:
            p.kill()
    for dtype in ("float32", "float64"):
        for name in ("force", "moment"):
            err = _rel(default[dtype][name], classic[dtype][name])
            assert err < LOADS_RTOL[dtype], f"{dtype} {name}: relative difference {err:.2e}"
        for integrator in ("euler", "rk4"):
            err = _rel(default[dtype][integrator], classic[dtype][integrator])
            assert err < ROLLOUT_RTOL[dtype], f"{dtype} {integrator}: relative difference {err:.2e}"
