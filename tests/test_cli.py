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
