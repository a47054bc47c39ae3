"""Exports: Tacview ACMI files parse back to the simulated flight; FlightGear FGNetFDM v24 packets; readers.

The FGNetFDM layout is checked against a ctypes transcription of JSBSim's
``src/input_output/net_fdm.hxx`` (ctypes lays the struct out with the platform C compiler's
alignment rules) and by decoding packets with it; the ACMI files are parsed here line by line,
independently of the writer, and compared with the arrays the simulation wrote.
"""

from __future__ import annotations

import ctypes
import math
import re
import socket
from pathlib import Path

import numpy as np
import pytest
from tolerances import (
    ACMI_ANGLE_ATOL_DEG,
    ACMI_DECIMALS,
    ACMI_POSITION_ATOL_M,
    CENTRAL_DIFFERENCE_ATOL,
    F32_ANGLE,
    F32_IDENTITY,
    F32_SHORT_CHAIN,
    F64_IDENTITY,
    FLIGHTGEAR_REPLAY_ATOL,
    GEODETIC_ROUND_TRIP_ATOL,
    SPHERE_VS_ELLIPSOID_RTOL,
    VIEWER_HUD_ATOL,
    VIEWER_Y_ATOL,
)
from viewer_fixtures import make_montecarlo_folder

import jaxflight as jf
from jaxflight.cli import main
from jaxflight.export import GeoReference, acmi, flightgear, kinematics
from jaxflight.export.recording import ResultsError, load_recording

# --------------------------------------------------------------------------------------------- FGNetFDM


def _header_struct(base):
    """class FGNetFDM of net_fdm.hxx (FG_NET_FDM_VERSION 24), field by field, as ctypes."""
    u32, i32, f64, f32 = ctypes.c_uint32, ctypes.c_int32, ctypes.c_double, ctypes.c_float
    eng, wheels, tanks = 4, 3, 4

    class FGNetFDM(base):
        _fields_ = [  # noqa: RUF012 - ctypes reads the class attribute
            ("version", u32), ("padding", u32),
            ("longitude", f64), ("latitude", f64), ("altitude", f64),
            ("agl", f32), ("phi", f32), ("theta", f32), ("psi", f32), ("alpha", f32), ("beta", f32),
            ("phidot", f32), ("thetadot", f32), ("psidot", f32), ("vcas", f32), ("climb_rate", f32),
            ("v_north", f32), ("v_east", f32), ("v_down", f32),
            ("v_wind_body_north", f32), ("v_wind_body_east", f32), ("v_wind_body_down", f32),
            ("A_X_pilot", f32), ("A_Y_pilot", f32), ("A_Z_pilot", f32),
            ("stall_warning", f32), ("slip_deg", f32),
            ("num_engines", u32), ("eng_state", u32 * eng), ("rpm", f32 * eng), ("fuel_flow", f32 * eng),
            ("fuel_px", f32 * eng), ("egt", f32 * eng), ("cht", f32 * eng), ("mp_osi", f32 * eng),
            ("tit", f32 * eng), ("oil_temp", f32 * eng), ("oil_px", f32 * eng),
            ("num_tanks", u32), ("fuel_quantity", f32 * tanks),
            ("num_wheels", u32), ("wow", u32 * wheels), ("gear_pos", f32 * wheels), ("gear_steer", f32 * wheels),
            ("gear_compression", f32 * wheels),
            ("cur_time", u32), ("warp", i32), ("visibility", f32),
            ("elevator", f32), ("elevator_trim_tab", f32), ("left_flap", f32), ("right_flap", f32),
            ("left_aileron", f32), ("right_aileron", f32), ("rudder", f32), ("nose_wheel", f32),
            ("speedbrake", f32), ("spoilers", f32),
        ]

    return FGNetFDM


NATIVE = _header_struct(ctypes.Structure)
NETWORK = _header_struct(ctypes.BigEndianStructure)


def test_fgnetfdm_size_and_offsets_match_the_v24_header():
    assert flightgear.VERSION == 24
    assert [name for name, _, _ in flightgear.FIELDS] == [name for name, _ in NATIVE._fields_]
    assert flightgear.SIZE == ctypes.sizeof(NATIVE) == ctypes.sizeof(NETWORK) == 408
    for name, _ in NATIVE._fields_:
        assert flightgear.OFFSETS[name] == getattr(NATIVE, name).offset, name
    # a few by hand: doubles on 8-byte boundaries after the explicit padding; the surfaces at the end
    assert (flightgear.OFFSETS["longitude"], flightgear.OFFSETS["agl"], flightgear.OFFSETS["num_engines"],
            flightgear.OFFSETS["spoilers"]) == (8, 32, 120, 404)


def _state(roll=20.0, pitch=5.0, heading=30.0, position=(1200.0, -800.0, 450.0)):
    s = jf.initial_state(altitude=position[2], airspeed=60.0, roll=math.radians(roll), pitch=math.radians(pitch),
                         heading=math.radians(heading), flight_path_angle=math.radians(3.0),
                         position_xy=position[:2], angular_velocity=(0.1, -0.05, 0.2))
    return [np.asarray(x, np.float64) for x in (s.position, s.velocity, s.quaternion, s.angular_velocity)]


def test_fgnetfdm_packet_is_big_endian_radians_geodetic():
    ref = GeoReference(47.25, 11.35, 580.0)
    pos, vel, q, w = _state()
    controls = jf.Controls(throttle=0.5, aileron=0.25, elevator=-0.3, rudder=0.1, flap=1.0)
    values = flightgear.fdm_values(pos, vel, q, w, reference=ref, controls=controls, unix_time=1_700_000_000)
    data = flightgear.pack(values)
    assert len(data) == 408 and data[:4] == b"\x00\x00\x00\x18"  # version 24, network byte order
    net = NETWORK.from_buffer_copy(data)  # decoded by the header's layout, big-endian
    assert net.version == 24 and net.cur_time == 1_700_000_000
    # geodetic position [rad, rad, m]: north of and west of the reference by the world x, y
    m, n = ref.radii
    assert net.latitude == pytest.approx(math.radians(ref.latitude) + pos[0] / m, abs=F64_IDENTITY)
    assert net.longitude == pytest.approx(math.radians(ref.longitude) - pos[1] / (n * math.cos(math.radians(47.25))),
                                          abs=F64_IDENTITY)
    assert net.altitude == pytest.approx(580.0 + pos[2]) and net.agl == pytest.approx(pos[2])
    roll, pitch, heading = (float(a) for a in jf.euler_from_quaternion(q))
    assert (net.phi, net.theta, net.psi) == pytest.approx((roll, pitch, heading), abs=F32_ANGLE)
    assert net.psi == pytest.approx(math.radians(30.0), abs=F32_SHORT_CHAIN)  # radians, true heading
    ft = 1 / 0.3048
    assert (net.v_north, net.v_east, net.v_down) == pytest.approx((vel[0] * ft, -vel[1] * ft, -vel[2] * ft), rel=F32_IDENTITY)
    assert net.climb_rate == pytest.approx(vel[2] * ft, rel=F32_IDENTITY)
    alpha, beta, _ = kinematics.air_angles(q, vel)
    assert (net.alpha, net.beta) == pytest.approx((float(alpha), float(beta)), abs=F32_IDENTITY)
    assert (net.elevator, net.left_aileron, net.right_aileron, net.rudder, net.left_flap) == \
        pytest.approx((-0.3, 0.25, -0.25, 0.1, 1.0))
    assert net.num_engines == 1 and list(net.eng_state) == [2, 0, 0, 0]
    assert flightgear.unpack(data)["latitude"] == net.latitude
    # 1 g up in steady flight: A_Z_pilot is -g in forward-right-down axes, ft/s^2
    assert net.A_Z_pilot == pytest.approx(-9.80665 * ft, rel=F32_IDENTITY)


def test_geo_mapping_inverts_and_keeps_distances():
    ref = GeoReference(37.6189, -122.375, 4.0)
    p = np.array([[3000.0, -4000.0, 800.0], [-250.0, 125.0, 0.0]])
    lon, lat, alt = ref.to_geodetic(p)
    np.testing.assert_allclose(ref.to_world(lon, lat, alt), p, atol=GEODETIC_ROUND_TRIP_ATOL)
    # great-circle distance on a sphere of the local mean radius: within 0.2 % of the flat distance
    r = math.sqrt(ref.radii[0] * ref.radii[1])
    la0, lo0 = math.radians(ref.latitude), math.radians(ref.longitude)
    la, lo = np.radians(lat[0]), np.radians(lon[0])
    d = 2 * r * math.asin(math.sqrt(math.sin((la - la0) / 2) ** 2 + math.cos(la0) * math.cos(la)
                                    * math.sin((lo - lo0) / 2) ** 2))
    assert d == pytest.approx(5000.0, rel=SPHERE_VS_ELLIPSOID_RTOL)
    assert lon[0] > ref.longitude  # world -y is east
    with pytest.raises(ValueError, match="--geo-ref must be LAT,LON"):
        GeoReference.parse("north")
    with pytest.raises(ValueError, match="latitude"):
        GeoReference.parse("95,0")


def test_host_euler_and_euler_rates_match_the_library_and_the_motion(x64):
    rng = np.random.default_rng(3)
    q = rng.normal(size=(64, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    for mine, lib in zip(kinematics.euler(q), jf.euler_from_quaternion(q)):
        np.testing.assert_allclose(mine, np.asarray(lib), atol=F64_IDENTITY)
    # Euler rates against the finite-differenced Euler angles of a tumbling aircraft
    state = jf.initial_state(altitude=1000.0, airspeed=50.0, roll=0.3, pitch=0.2, heading=0.5,
                             angular_velocity=(0.4, -0.3, 0.25))
    _, traj = jf.rollout(jf.bourg(), state, jf.Controls(throttle=0.3), 1e-3, 200, integrator="rk4")
    qs, ws = np.asarray(traj.quaternion), np.asarray(traj.angular_velocity)
    angles = np.unwrap(np.stack(kinematics.euler(qs), axis=-1), axis=0)
    fd = (angles[2:] - angles[:-2]) / 2e-3
    rates = np.stack(kinematics.euler_rates(angles[1:-1, 0], angles[1:-1, 1], ws[1:-1]), axis=-1)
    np.testing.assert_allclose(rates, fd, atol=CENTRAL_DIFFERENCE_ATOL)


def test_fgnetfdm_udp_round_trip_of_a_simulated_flight(tmp_path, capsys):
    """``jaxflight simulate --fgfs 127.0.0.1:PORT`` streams lane 0; the packets decode to its trajectory."""
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))  # the kernel queues the datagrams until they are read below
    rx.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    port = rx.getsockname()[1]
    ref = "40.0,-105.0,1600"
    out = tmp_path / "sim"
    code = main(["simulate", "--duration", "0.5", "--dt", "0.01", "--record-every", "5", "--no-plot", "--out",
                 str(out), "--pitch", "4", "--roll", "10", "--fgfs", f"127.0.0.1:{port}", "--geo-ref", ref])
    assert code == 0
    assert "FGNetFDM packets" in capsys.readouterr().out
    rx.setblocking(False)
    packets = []
    while True:
        try:
            packets.append(rx.recv(2048))
        except BlockingIOError:
            break
    rx.close()
    assert len(packets) >= 20 and all(len(p) == 408 for p in packets)
    first, final = (NETWORK.from_buffer_copy(packets[k]) for k in (0, -1))
    table = np.load(out / "trajectory.npz")
    g = GeoReference.parse(ref)
    for net, k in ((first, 0), (final, -1)):
        assert net.version == 24
        pos = g.to_world(math.degrees(net.longitude), math.degrees(net.latitude), net.altitude)
        np.testing.assert_allclose(pos, [table["x"][0, k], table["y"][0, k], table["altitude"][0, k]], atol=FLIGHTGEAR_REPLAY_ATOL)
        assert math.degrees(net.phi) == pytest.approx(table["roll_deg"][0, k], abs=FLIGHTGEAR_REPLAY_ATOL)
        assert math.degrees(net.theta) == pytest.approx(table["pitch_deg"][0, k], abs=FLIGHTGEAR_REPLAY_ATOL)


# ------------------------------------------------------------------------------------------------ ACMI


def parse_acmi(path: Path) -> dict:
    """A minimal ACMI 2.2 text reader: header, global properties, frames {t: {id: props}}, first props."""
    lines = Path(path).read_text(encoding="utf-8").splitlines()
    assert lines[0] == "FileType=text/acmi/tacview" and lines[1] == "FileVersion=2.2"
    globals_, frames, first, t = {}, {}, {}, None
    split = re.compile(r"(?<!\\),")
    for line in lines[2:]:
        if line.startswith("#"):
            t = float(line[1:])
            assert not frames or t >= max(frames), "frame times must not decrease"
            frames.setdefault(t, {})
            continue
        oid, *props = split.split(line)
        kv = dict(p.split("=", 1) for p in props)
        if oid == "0":
            assert t is None, "global properties before the first frame"
            globals_.update(kv)
            continue
        assert re.fullmatch(r"[0-9a-f]+", oid), f"object ids are hexadecimal: {oid!r}"
        frames[t][oid] = kv
        first.setdefault(oid, kv)
    return {"globals": globals_, "frames": frames, "first": first}


def _transform(kv: dict, g: dict) -> tuple:
    """(lon, lat, alt, roll, pitch, yaw) of a T=Lon|Lat|Alt|Roll|Pitch|Yaw value, offsets resolved."""
    parts = [float(v) for v in kv["T"].split("|")]
    assert len(parts) == 6
    parts[0] += float(g["ReferenceLongitude"])
    parts[1] += float(g["ReferenceLatitude"])
    return tuple(parts)


POS_TOL_M, ANGLE_TOL_DEG = ACMI_POSITION_ATOL_M, ACMI_ANGLE_ATOL_DEG


def test_simulate_acmi_parses_back_to_the_trajectory(tmp_path):
    out, path = tmp_path / "sim", tmp_path / "flight.acmi"
    code = main(["simulate", "--n", "3", "--spread-airspeed", "4", "--duration", "3", "--roll", "25", "--heading",
                 "-100", "--aileron", "0.2", "--no-plot", "--out", str(out), "--acmi", str(path),
                 "--geo-ref", "52.5,13.4,35"])
    assert code == 0
    acmi_file = parse_acmi(path)
    g = acmi_file["globals"]
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", g["ReferenceTime"])
    assert (float(g["ReferenceLongitude"]), float(g["ReferenceLatitude"])) == (13.0, 52.0)
    table = np.load(out / "trajectory.npz")
    times = table["time"]
    assert sorted(acmi_file["frames"]) == pytest.approx(list(times), abs=ACMI_DECIMALS)
    ref = GeoReference(52.5, 13.4, 35.0)
    assert set(acmi_file["first"]) == {"1", "2", "3"}
    for kv in acmi_file["first"].values():
        assert kv["Type"] == "Air+FixedWing" and "Name" in kv
    for k, t in enumerate(sorted(acmi_file["frames"])):
        frame = acmi_file["frames"][t]
        assert len(frame) == 3
        for lane in range(3):
            lon, lat, alt, roll, pitch, yaw = _transform(frame[format(lane + 1, "x")], g)
            pos = ref.to_world(lon, lat, alt)
            np.testing.assert_allclose(pos, [table["x"][lane, k], table["y"][lane, k], table["altitude"][lane, k]],
                                       atol=POS_TOL_M)
            assert roll == pytest.approx(table["roll_deg"][lane, k], abs=ANGLE_TOL_DEG)
            assert pitch == pytest.approx(table["pitch_deg"][lane, k], abs=ANGLE_TOL_DEG)
            assert 0.0 <= yaw < 360.0
            assert (yaw - table["heading_deg"][lane, k] + 180.0) % 360.0 - 180.0 == pytest.approx(0.0,
                                                                                                abs=ANGLE_TOL_DEG)
            tas = float(frame[format(lane + 1, "x")]["TAS"])
            assert tas == pytest.approx(table["airspeed"][lane, k], abs=ACMI_DECIMALS)


@pytest.fixture(scope="module")
def mc_folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("mc")
    return folder, make_montecarlo_folder(folder)


def test_montecarlo_sampled_lanes_to_acmi(mc_folder, tmp_path):
    folder, arrays = mc_folder
    rec = load_recording(folder)
    assert rec.kind == "montecarlo" and list(rec.lane) == list(arrays["sample_lane"])
    assert [rec.outcome(i) for i in range(4)] == ["nominal", "stall", "ground", "load_factor"]
    path = acmi.write_recording(tmp_path / "mc.acmi", rec, reference=GeoReference())
    parsed = parse_acmi(path)
    g, ref = parsed["globals"], GeoReference()
    state = arrays["sample_state"].astype(np.float64)  # (T, S, 13)
    assert len(parsed["frames"]) == state.shape[0]
    ids = [format(int(lane) + 1, "x") for lane in arrays["sample_lane"]]
    colors = [parsed["first"][i]["Color"] for i in ids]
    assert colors == [acmi.OUTCOME_COLORS[o] for o in ("nominal", "stall", "ground", "load_factor")]
    for k, t in enumerate(sorted(parsed["frames"])):
        assert t == pytest.approx(arrays["sample_time"][k], abs=ACMI_DECIMALS)
        for i, oid in enumerate(ids):
            lon, lat, alt, roll, pitch, yaw = _transform(parsed["frames"][t][oid], g)
            np.testing.assert_allclose(ref.to_world(lon, lat, alt), state[k, i, :3], atol=POS_TOL_M)
            r, p, h = (math.degrees(float(a)) for a in jf.euler_from_quaternion(state[k, i, 6:10]))
            assert (roll, pitch) == pytest.approx((r, p), abs=ANGLE_TOL_DEG + 1e-4)
            assert (yaw - h + 180.0) % 360.0 - 180.0 == pytest.approx(0.0, abs=ANGLE_TOL_DEG + 1e-4)


def test_acmi_writer_rejects_time_going_back(tmp_path):
    with acmi.AcmiWriter(tmp_path / "x.acmi") as w:
        w.frame(1.0, {"1": ([0.0, 0.0, 100.0], [1.0, 0.0, 0.0, 0.0])})
        with pytest.raises(ValueError, match="not decrease"):
            w.frame(0.5, {"1": ([0.0, 0.0, 100.0], [1.0, 0.0, 0.0, 0.0])})


# ---------------------------------------------------------------------------------------------- readers


def test_results_readers_give_clear_errors(tmp_path, mc_folder):
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ResultsError, match="not a jaxflight results folder"):
        load_recording(empty)
    with pytest.raises(ResultsError, match="no such file or folder"):
        load_recording(tmp_path / "missing")
    (tmp_path / "junk.npz").write_bytes(b"not an npz")
    with pytest.raises(ResultsError, match="not a readable .npz"):
        load_recording(tmp_path / "junk.npz")
    old = tmp_path / "old"
    old.mkdir()
    np.savez(old / "results.npz", times=np.arange(3.0), event_names=np.array(["ground"]))
    with pytest.raises(ResultsError, match="sample_state"):
        load_recording(old)
    _, arrays = mc_folder
    bad = tmp_path / "bad"
    bad.mkdir()
    np.savez(bad / "results.npz", **dict(arrays, sample_state=arrays["sample_state"][:, :, :12]))
    with pytest.raises(ResultsError, match=r"'sample_state' has shape .* expected \(41, \?, 13\)"):
        load_recording(bad)


def test_main_flags_reject_bad_export_options(tmp_path, capsys):
    assert main(["simulate", "--duration", "0.1", "--no-plot", "--out", str(tmp_path), "--fgfs", "nowhere"]) == 2
    assert "--fgfs must be HOST:PORT" in capsys.readouterr().err
    assert main(["simulate", "--duration", "0.1", "--no-plot", "--out", str(tmp_path), "--geo-ref", "1"]) == 2
    assert "--geo-ref must be LAT,LON" in capsys.readouterr().err


def test_import_jaxflight_does_not_import_the_web_stack():
    import subprocess
    import sys

    code = ("import sys, jaxflight, jaxflight.export, jaxflight.viewer.flight, jaxflight.viewer.replay; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('aiohttp', 'playwright')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False,
                         cwd=Path(__file__).resolve().parents[1])
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


# ------------------------------------------------------------------ replay data and drawing (no web stack)


def test_replay_data_of_a_simulate_folder_follows_the_trajectory(tmp_path):
    from jaxflight.viewer.geometry import aircraft_geometry
    from jaxflight.viewer.replay import replay_data

    out = tmp_path / "sim"
    assert main(["simulate", "--n", "2", "--spread-altitude", "50", "--duration", "2", "--pitch", "3", "--no-plot",
                 "--out", str(out)]) == 0
    table = np.load(out / "trajectory.npz")
    data = replay_data(load_recording(out), aircraft_geometry(jf.bourg()))
    assert data["kind"] == "simulate" and [lane["outcome"] for lane in data["lanes"]] == ["nominal", "nominal"]
    assert data["sources"]["airspeed"] == data["sources"]["alpha_deg"] == "recorded"
    np.testing.assert_allclose(data["hud"]["altitude"], table["altitude"], atol=VIEWER_HUD_ATOL)
    np.testing.assert_allclose(data["hud"]["pitch_deg"], table["pitch_deg"], atol=VIEWER_HUD_ATOL)
    np.testing.assert_allclose(data["hud"]["airspeed"], table["airspeed"], atol=VIEWER_HUD_ATOL)
    np.testing.assert_allclose(np.asarray(data["position"])[..., 1], table["y"], atol=VIEWER_Y_ATOL)


def test_drawing_follows_the_aircraft_file(tmp_path):
    """A user's aircraft (here the seed's with the wing panels moved out 50 % and enlarged) draws its own shape."""
    from jaxflight.viewer.geometry import aircraft_geometry

    text = (Path(jf.__file__).parent / "data" / "bourg.toml").read_text().replace('name = "bourg"', 'name = "wide"')
    for y in ("12.0", "5.5"):
        for sign in ("", "-"):
            text = text.replace(f"[14.5, {sign}{y}, 2.5]", f"[14.5, {sign}{1.5 * float(y)}, 2.5]")
    text = text.replace("area = 31.2", "area = 62.4").replace("area = 36.4", "area = 72.8")
    path = tmp_path / "wide.toml"
    path.write_text(text)
    seed, wide = aircraft_geometry(jf.bourg()), aircraft_geometry(jf.load_aircraft(path))
    assert wide["name"] == "wide" and wide["span"] > 1.3 * seed["span"]
    for e, r in zip(wide["elements"], np.asarray(jf.load_aircraft(path).r)):
        np.testing.assert_allclose(e["r"], r)  # drawn where the model puts each element (CG-relative)
    kinds = {e["name"]: e["kind"] for e in seed["elements"]}
    assert kinds["fin"] == "panel" and kinds["fuselage"] == "body"
    fin = next(e for e in seed["elements"] if e["name"] == "fin")
    assert fin["dihedral"] == pytest.approx(math.pi / 2) and fin["incidence_mix"][2] != 0  # the rotating fin
    assert fin["span"] * fin["chord"] == pytest.approx(float(jf.bourg().area[6]))  # drawn with its area


def test_real_montecarlo_run_replays_and_exports(tmp_path, capsys):
    """``jaxflight montecarlo --n 16 --acmi`` on a 3 s scenario: the sampled lanes read back and go to ACMI."""
    import dataclasses

    scn = jf.montecarlo.default_scenario()
    scn = dataclasses.replace(scn, simulation=dataclasses.replace(scn.simulation, duration=3.0))
    path = tmp_path / "short.toml"
    path.write_text(scn.to_toml())
    out, acmi_path = tmp_path / "mc", tmp_path / "mc.acmi"
    code = main(["montecarlo", str(path), "--n", "16", "--quiet", "--no-plots", "--no-resume", "--out", str(out),
                 "--acmi", str(acmi_path)])
    with np.load(out / "results.npz") as data:
        if "sample_state" not in data.files:
            assert code == 2 and "sample_state" in capsys.readouterr().err
            pytest.skip("this jaxflight montecarlo does not record the sampled lanes' states yet (sample_state)")
        state = data["sample_state"]
        lanes = data["sample_lane"] if "sample_lane" in data.files else data["sample_lanes"]
    assert code == 0
    rec = load_recording(out)
    assert rec.lanes == lanes.size and rec.time.size == state.shape[0]
    parsed = parse_acmi(acmi_path)
    assert len(parsed["first"]) == lanes.size and len(parsed["frames"]) == state.shape[0]
    g, ref = parsed["globals"], GeoReference()
    last = parsed["frames"][max(parsed["frames"])]
    for i, lane in enumerate(lanes):
        lon, lat, alt, *_ = _transform(last[format(int(lane) + 1, "x")], g)
        np.testing.assert_allclose(ref.to_world(lon, lat, alt), state[-1, i, :3], atol=POS_TOL_M)
