"""The shipped Cessna 172 (``jf.load_aircraft("c172")``): its file, its mass properties against
JSBSim's c172x, trim and 60 s of flight, every CLI command with ``--aircraft c172``, and one small
check against JSBSim itself when it is installed (the full validation is benchmarks/c172_jsbsim.py).
"""

import csv
import math

import jax
import numpy as np
import pytest
from tolerances import SIX_DIGITS_ATOL

import jaxflight as jf

SLUG, FT, LB = 14.593902937206364, 0.3048, 0.45359237


@pytest.fixture(scope="module")
def c172():
    with jax.enable_x64(True):
        return jf.load_aircraft("c172")


def test_file_validates_and_carries_its_sources(c172):
    from jaxflight.io.aircraft_file import SHIPPED, _DATA

    text = (_DATA / SHIPPED["c172"]).read_text()
    for key in ("[POH]", "[JSB]", "[A&vD]", "NACA 2412", "NACA 0012"):
        assert key in text, key
    assert c172.name == "c172" and c172.num_elements == 17
    assert c172.element_names[:7] == ("port aileron", "port flap", "starboard flap", "starboard aileron",
                                      "port elevator", "starboard elevator", "fin")
    # published geometry: 174 ft^2 of wing on a 36 ft span (aspect ratio 7.45), 21.9 and 16.5 ft^2 of tail
    area = np.asarray(c172.area) / FT**2
    assert area[:4].sum() == pytest.approx(174.0, rel=1e-9)
    assert area[4:6].sum() == pytest.approx(21.9, rel=1e-9) and area[6] == pytest.approx(16.5, rel=1e-9)
    np.testing.assert_allclose(np.asarray(c172.tables.aspect_ratio)[:4], 36.0**2 / 174.0, rtol=1e-5)
    span = 2 * np.max(np.abs(np.asarray(c172.element_position)[:4, 1])) / FT
    assert 24.0 < span < 36.0  # panel centroids inside the 36 ft span
    assert float(c172.power) > 0.0 and float(c172.max_thrust) == 0.0


def test_mass_properties_are_jsbsim_c172x_loaded(c172):
    """JSBSim 1.3.3's c172x as shipped (inertia/* properties after loading): 2480 lb, CG, inertia."""
    assert float(c172.mass) / LB == pytest.approx(2480.0, rel=1e-9)
    cg_in = np.asarray(c172.cg) / 0.0254
    # JSBSim structural frame (x aft, y right, z up) -> design frame (x forward, y port, z up)
    # (its lateral CG, 4.23 in right, is mostly an 80 lb point mass 144 in out on the right wing, which the
    # model splits into two 40 lb halves at +-144 in: the CG moves by 80 * 144 / 2480 in, the inertia by < 0.5 %)
    np.testing.assert_allclose([-cg_in[0], -cg_in[1], cg_in[2]],
                               [45.48951612903226, 4.22741935483871 - 80.0 * 144.0 / 2480.0, 35.42701612903226],
                               rtol=0, atol=SIX_DIGITS_ATOL)  # the file keeps 6 significant digits
    inertia = np.diag(np.asarray(c172.inertia)) / (SLUG * FT * FT)
    np.testing.assert_allclose(inertia, [2095.7348788760423, 1505.011877980948, 3150.439300659332], rtol=5e-3)


def test_trims_and_flies_60_s_from_trim(c172):
    with jax.enable_x64(True):
        r = jf.trim(c172, 50.0, 1000.0, method="newton")
        assert bool(r.converged), r.describe()
        assert 0.0 < float(r.controls.throttle) < 1.0
        final, traj = jf.rollout(c172, r.state, r.controls, 0.01, 6000, integrator="rk4", record_every=100)
    assert int(final.status) == 0
    h = np.asarray(traj.position[:, 2])
    v = np.linalg.norm(np.asarray(traj.velocity), axis=-1)
    # an exact equilibrium: what grows is rounding through the slow unstable spiral
    assert np.max(np.abs(h - 1000.0)) < 0.5 and np.max(np.abs(v - 50.0)) < 0.05


def test_every_cli_command_takes_aircraft_c172(tmp_path, capsys):
    from jaxflight.cli import main

    assert main(["trim", "--aircraft", "c172", "--airspeed", "35,50", "--altitude", "1000", "--method", "newton",
                 "--out", str(tmp_path / "trim")]) == 0
    with open(tmp_path / "trim" / "trim.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["status"] for r in rows] == ["0", "0"]
    assert main(["simulate", "--aircraft", "c172", "--trim", "--airspeed", "50", "--duration", "60", "--dt", "0.02",
                 "--no-plot", "--out", str(tmp_path / "sim")]) == 0
    table = np.load(tmp_path / "sim" / "trajectory.npz")
    assert abs(float(table["altitude"][0, -1]) - 1000.0) < 2.0
    assert abs(float(table["airspeed"][0, -1]) - 50.0) < 0.5
    scenario = tmp_path / "short.toml"
    scenario.write_text('name = "c172 check"\n[simulation]\nduration = 60.0\ndt = 0.02\nrecord_interval = 1.0\n'
                        '[initial]\naltitude = 1000.0\nairspeed = 50.0\n[controls]\nmode = "autopilot"\n'
                        '[controls.autopilot]\nairspeed_target = 50.0\n')
    assert main(["montecarlo", str(scenario), "--aircraft", "c172", "--n", "4", "--devices", "1", "--quiet",
                 "--no-plots", "--out", str(tmp_path / "mc")]) == 0
    out = capsys.readouterr().out
    assert "aircraft c172" in out
    final = np.load(tmp_path / "mc" / "results.npz")
    names = list(final["outputs"])
    speed = final["record_mean"][:, names.index("airspeed")]
    assert abs(float(speed[-1]) - 50.0) < 1.0
    records = tmp_path / "rec.npz"
    assert main(["fit", "--aircraft", "c172", "--make-records", str(records), "--duration", "4",
                 "--airspeed", "45"]) == 0
    assert main(["fit", str(records), "--aircraft", "c172", "--free", "cl_scale", "--groups", "demo",
                 "--adam-steps", "5", "--finish-steps", "3", "--no-progress", "--no-plot",
                 "--out", str(tmp_path / "fitted.toml")]) == 0
    assert jf.load_aircraft(tmp_path / "fitted.toml").num_elements == 17


def test_smoke_against_jsbsim_trim(tmp_path, monkeypatch):
    """Level trim at 50 m/s, 1000 m against JSBSim's c172x (skipped without the bench extra)."""
    jsbsim = pytest.importorskip("jsbsim")
    monkeypatch.chdir(tmp_path)  # c172x writes JSBout172B.csv to the working directory
    fdm = jsbsim.FGFDMExec(None)
    fdm.set_debug_level(0)
    assert fdm.load_model("c172x")
    fdm.disable_output()  # no JSBout172B.csv in the working directory
    fdm["ic/h-sl-ft"] = 1000.0 / FT
    fdm["ic/vt-fps"] = 50.0 / FT
    fdm["ic/gamma-deg"] = 0.0
    fdm.run_ic()
    fdm["propulsion/set-running"] = -1
    fdm["simulation/do_simple_trim"] = 1
    elevator_deg = math.degrees(fdm["fcs/elevator-pos-rad"])
    with jax.enable_x64(True):
        ours = jf.trim(jf.load_aircraft("c172"), 50.0, 1000.0, method="newton")
    assert abs(math.degrees(float(ours.alpha)) - fdm["aero/alpha-deg"]) < 1.0
    assert abs(float(ours.controls.throttle) - fdm["fcs/throttle-cmd-norm"]) < 0.05
    assert np.sign(float(ours.controls.elevator)) == np.sign(elevator_deg)
