"""The ``jaxflight`` command: the simulate job end to end, and clear errors."""

import csv

import numpy as np
import pytest

from jaxflight.cli import main


def test_simulate_writes_npz_csv_and_png(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["simulate", "--n", "3", "--spread-airspeed", "2", "--duration", "2", "--dt", "0.02",
                 "--integrator", "euler", "--record-every", "5", "--out", str(out)])
    assert code == 0
    text = capsys.readouterr().out
    assert "3 aircraft" in text and "altitude [m]" in text and "M aircraft-steps/s" in text
    data = np.load(out / "trajectory.npz", allow_pickle=False)
    assert data["altitude"].shape == (3, 21) and data["time"][-1] == pytest.approx(2.0)
    np.testing.assert_allclose(data["altitude"][:, 0], 1000.0)
    assert np.all(np.isfinite(data["airspeed"]))
    with open(out / "trajectory.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0][:3] == ["lane", "time [s]", "x [m]"] and len(rows) == 1 + 3 * 21
    assert (out / "trajectory.png").stat().st_size > 10_000


@pytest.mark.parametrize("flags,message", [
    (["--dt", "0"], "--dt must be"),
    (["--n", "0"], "--n must be"),
    (["--wind", "1,2"], "--wind must be"),
    (["--aircraft", "/nonexistent/plane.toml"], "--aircraft: no such file"),
    (["--altitude", "nan"], "--altitude must be finite"),
])
def test_simulate_bad_flags_give_clear_errors(tmp_path, capsys, flags, message):
    code = main(["simulate", "--duration", "0.1", "--no-plot", "--out", str(tmp_path)] + flags)
    assert code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


# ---------------------------------------------------------------------------------------------- compilation cache

SIMULATE_SHORT = ["simulate", "--duration", "0.2", "--dt", "0.02", "--integrator", "euler", "--no-plot"]


def _cli(tmp_path, args, **env):
    """Run ``python -m jaxflight ARGS`` with its own XDG cache home; returns the cache folder's files."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    tmp_path.mkdir(parents=True, exist_ok=True)
    environ = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_", "JAXFLIGHT_"))}
    environ.update(PYTHONPATH=str(root) + os.pathsep + environ.get("PYTHONPATH", ""),
                   XDG_CACHE_HOME=str(tmp_path / "xdg"), **env)
    res = subprocess.run([sys.executable, "-m", "jaxflight", *args, "--out", str(tmp_path / "out")], cwd=tmp_path,
                         env=environ, capture_output=True, text=True, timeout=600, check=False)
    assert res.returncode == 0, res.stderr
    cache = tmp_path / "xdg" / "jaxflight" / "jax"
    return sorted(p.name for p in cache.iterdir()) if cache.exists() else []


def test_compile_cache_folder_and_switches():
    from jaxflight.cli import compile_cache_dir

    assert compile_cache_dir(environ={"XDG_CACHE_HOME": "/x/cache"}) == "/x/cache/jaxflight/jax"
    home = compile_cache_dir(environ={})
    assert home.endswith("/.cache/jaxflight/jax") and not home.startswith("~")
    assert compile_cache_dir(environ={"JAXFLIGHT_COMPILE_CACHE": "/data/jf"}) == "/data/jf"
    assert compile_cache_dir(environ={"JAXFLIGHT_COMPILE_CACHE": "1", "XDG_CACHE_HOME": "/c"}) == "/c/jaxflight/jax"
    for off in ("0", "off", "false", "No"):
        assert compile_cache_dir(environ={"JAXFLIGHT_COMPILE_CACHE": off}) is None
    assert compile_cache_dir(environ={"JAXFLIGHT_COMPILATION_CACHE": "off"}) is None  # the older name
    assert compile_cache_dir(False, environ={"XDG_CACHE_HOME": "/c"}) is None  # --no-compile-cache


def test_cli_keeps_compiled_programs_in_the_user_cache_unless_switched_off(tmp_path):
    # on by default: the command's programs land in $XDG_CACHE_HOME/jaxflight/jax
    assert len(_cli(tmp_path / "on", SIMULATE_SHORT)) >= 1
    # off with the flag, or with the environment variable
    assert _cli(tmp_path / "flag", ["--no-compile-cache", *SIMULATE_SHORT]) == []
    assert _cli(tmp_path / "env", SIMULATE_SHORT, JAXFLIGHT_COMPILE_CACHE="0") == []
