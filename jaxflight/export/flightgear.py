"""FlightGear native-FDM packets (``FGNetFDM``, version 24) and a UDP sender.

FlightGear started with ``--fdm=external --native-fdm=socket,in,60,,PORT,udp`` takes its
aircraft's position and attitude from these packets. The layout is the one of JSBSim's
``src/input_output/net_fdm.hxx`` (``FG_NET_FDM_VERSION = 24``): fixed-size fields in declaration
order, every double on an 8-byte boundary (the header's explicit ``padding`` after ``version``
sees to that), 408 bytes, all fields in network byte order (big-endian), as FlightGear's
``FGNetFDM2Props`` (``src/Network/native_fdm.cxx``) reads them.

Units are the struct's: positions geodetic (longitude, latitude [rad], altitude above sea level
[m]), angles and their rates [rad, rad/s], velocities [ft/s] (north / east / down, and body axes
forward / right / down relative to the air), pilot accelerations [ft/s^2] in body axes forward /
right / down, ``vcas`` in knots (what FlightGear's reader assumes; JSBSim's own writer sends
ft/s there), ``climb_rate`` [ft/s], surfaces normalised. jaxflight's flat world is placed on the
globe by a ``GeoReference`` (``jaxflight.export.geo``).
"""

from __future__ import annotations

import math
import socket
import struct
import time as _time
from collections.abc import Mapping

import numpy as np

from .geo import GeoReference
from .kinematics import air_angles, euler, euler_rates, to_body

#: ``FG_NET_FDM_VERSION`` of the layout below.
VERSION = 24
FG_MAX_ENGINES, FG_MAX_WHEELS, FG_MAX_TANKS = 4, 3, 4

#: (name, struct code, count) in the declaration order of ``net_fdm.hxx``:
#: I = uint32_t, i = int32_t, d = double, f = float.
FIELDS = (
    ("version", "I", 1), ("padding", "I", 1),
    ("longitude", "d", 1), ("latitude", "d", 1), ("altitude", "d", 1),
    ("agl", "f", 1), ("phi", "f", 1), ("theta", "f", 1), ("psi", "f", 1), ("alpha", "f", 1), ("beta", "f", 1),
    ("phidot", "f", 1), ("thetadot", "f", 1), ("psidot", "f", 1), ("vcas", "f", 1), ("climb_rate", "f", 1),
    ("v_north", "f", 1), ("v_east", "f", 1), ("v_down", "f", 1),
    ("v_wind_body_north", "f", 1), ("v_wind_body_east", "f", 1), ("v_wind_body_down", "f", 1),
    ("A_X_pilot", "f", 1), ("A_Y_pilot", "f", 1), ("A_Z_pilot", "f", 1),
    ("stall_warning", "f", 1), ("slip_deg", "f", 1),
    ("num_engines", "I", 1), ("eng_state", "I", FG_MAX_ENGINES), ("rpm", "f", FG_MAX_ENGINES),
    ("fuel_flow", "f", FG_MAX_ENGINES), ("fuel_px", "f", FG_MAX_ENGINES), ("egt", "f", FG_MAX_ENGINES),
    ("cht", "f", FG_MAX_ENGINES), ("mp_osi", "f", FG_MAX_ENGINES), ("tit", "f", FG_MAX_ENGINES),
    ("oil_temp", "f", FG_MAX_ENGINES), ("oil_px", "f", FG_MAX_ENGINES),
    ("num_tanks", "I", 1), ("fuel_quantity", "f", FG_MAX_TANKS),
    ("num_wheels", "I", 1), ("wow", "I", FG_MAX_WHEELS), ("gear_pos", "f", FG_MAX_WHEELS),
    ("gear_steer", "f", FG_MAX_WHEELS), ("gear_compression", "f", FG_MAX_WHEELS),
    ("cur_time", "I", 1), ("warp", "i", 1), ("visibility", "f", 1),
    ("elevator", "f", 1), ("elevator_trim_tab", "f", 1), ("left_flap", "f", 1), ("right_flap", "f", 1),
    ("left_aileron", "f", 1), ("right_aileron", "f", 1), ("rudder", "f", 1), ("nose_wheel", "f", 1),
    ("speedbrake", "f", 1), ("spoilers", "f", 1),
)

#: ``struct`` format of the whole packet (big-endian, no implicit padding: the layout has none).
FORMAT = ">" + "".join(f"{count}{code}" if count > 1 else code for _, code, count in FIELDS)
#: Size of a packet [bytes] (``sizeof(FGNetFDM)``).
SIZE = struct.calcsize(FORMAT)


def _offsets() -> dict:
    out, offset = {}, 0
    for name, code, count in FIELDS:
        out[name] = offset
        offset += struct.calcsize(">" + code) * count
    return out


#: Byte offset of each field in the packet.
OFFSETS = _offsets()

FT = 1.0 / 0.3048  # feet per metre
KNOT = 1852.0 / 3600.0  # metres per second in one knot
_INTS = {name for name, code, _ in FIELDS if code in "Ii"}


def pack(values: Mapping) -> bytes:
    """One packet from field values (name -> number, or sequence for the array fields).

    Missing fields are 0, except ``version`` (24). Unknown names and wrong array lengths raise
    ``ValueError``.
    """
    unknown = set(values) - set(OFFSETS)
    if unknown:
        raise ValueError(f"unknown FGNetFDM field(s): {', '.join(sorted(unknown))}")
    flat = []
    for name, code, count in FIELDS:
        v = values.get(name, VERSION if name == "version" else 0)
        seq = list(np.ravel(v)) if count > 1 else [v]
        if count > 1 and len(seq) < count:
            seq += [0] * (count - len(seq))
        if len(seq) != count:
            raise ValueError(f"FGNetFDM field {name!r} takes {count} value(s), got {len(seq)}")
        flat += [int(x) if name in _INTS else float(x) for x in seq]
    return struct.pack(FORMAT, *flat)


def unpack(data: bytes) -> dict:
    """Field values of one packet (the inverse of ``pack``; arrays as lists)."""
    if len(data) != SIZE:
        raise ValueError(f"an FGNetFDM packet has {SIZE} bytes, got {len(data)}")
    flat = struct.unpack(FORMAT, data)
    out, i = {}, 0
    for name, _, count in FIELDS:
        out[name] = flat[i] if count == 1 else list(flat[i:i + count])
        i += count
    return out


def fdm_values(position, velocity, quaternion, angular_velocity, *, reference: GeoReference | None = None,
               wind=(0.0, 0.0, 0.0), density_ratio: float = 1.0, specific_force=None, alpha=None, beta=None,
               stall: float = 0.0, controls=None, unix_time: float | None = None) -> dict:
    """``FGNetFDM`` field values for one aircraft state.

    Args:
      position: (3,) world [m]; velocity: (3,) world, relative to the ground [m/s];
      quaternion: (4,) body -> world; angular_velocity: (3,) body (p, q, r) [rad/s].
      reference: where the world origin is (default ``GeoReference()``).
      wind: (3,) world air velocity [m/s]; density_ratio: rho / rho_SL (for the calibrated
        airspeed, taken as the equivalent airspeed ``V sqrt(rho / rho_SL)``).
      specific_force: (3,) body [m/s^2] (what an accelerometer reads; default (0, 0, g)).
      alpha, beta: [rad], default the body-axis angles of the air-relative velocity.
      stall: 0..1 stall warning. controls: a ``jaxflight.Controls`` (or anything with its five
        attributes), default all zero. unix_time: default now.
    Returns:
      dict for ``pack``.
    """
    reference = GeoReference() if reference is None else reference
    pos = np.asarray(position, np.float64)
    vel = np.asarray(velocity, np.float64)
    q = np.asarray(quaternion, np.float64)
    omega = np.asarray(angular_velocity, np.float64)
    lon, lat, alt = reference.to_geodetic(pos)
    roll, pitch, heading = euler(q)
    v_air = vel - np.asarray(wind, np.float64)
    a, b, speed = air_angles(q, v_air)
    alpha = float(a if alpha is None else alpha)
    beta = float(b if beta is None else beta)
    phidot, thetadot, psidot = euler_rates(roll, pitch, omega)
    vb = to_body(q, v_air)  # forward, port, up
    f = np.array([0.0, 0.0, 9.80665]) if specific_force is None else np.asarray(specific_force, np.float64)
    c = controls
    get = (lambda name: float(np.asarray(getattr(c, name)))) if c is not None else (lambda name: 0.0)
    return {
        "version": VERSION,
        "longitude": math.radians(float(lon)), "latitude": math.radians(float(lat)), "altitude": float(alt),
        "agl": float(pos[2]), "phi": float(roll), "theta": float(pitch), "psi": float(heading) % (2 * math.pi),
        "alpha": alpha, "beta": beta,
        "phidot": float(phidot), "thetadot": float(thetadot), "psidot": float(psidot),
        "vcas": float(speed) * math.sqrt(max(float(density_ratio), 0.0)) / KNOT,
        "climb_rate": float(vel[2]) * FT,
        "v_north": float(vel[0]) * FT, "v_east": -float(vel[1]) * FT, "v_down": -float(vel[2]) * FT,
        "v_wind_body_north": float(vb[0]) * FT, "v_wind_body_east": -float(vb[1]) * FT,
        "v_wind_body_down": -float(vb[2]) * FT,
        "A_X_pilot": float(f[0]) * FT, "A_Y_pilot": -float(f[1]) * FT, "A_Z_pilot": -float(f[2]) * FT,
        "stall_warning": float(stall), "slip_deg": math.degrees(beta),
        "num_engines": 1, "eng_state": [2, 0, 0, 0],
        "cur_time": int(_time.time() if unix_time is None else unix_time) & 0xFFFFFFFF, "warp": 0,
        "visibility": 25000.0,
        "elevator": get("elevator"), "left_flap": get("flap"), "right_flap": get("flap"),
        "left_aileron": get("aileron"), "right_aileron": -get("aileron"), "rudder": get("rudder"),
        "nose_wheel": get("rudder"),
    }


def parse_address(text: str, flag: str = "--fgfs") -> tuple[str, int]:
    """``"HOST:PORT"`` -> (host, port), with a clear error for anything else."""
    host, sep, port = str(text).rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"{flag} must be HOST:PORT (e.g. 127.0.0.1:5550), got {text!r}")
    return host.strip("[]"), int(port)


class FlightGearSender:
    """Sends ``FGNetFDM`` packets over UDP to one FlightGear (``send``; ``close`` when done).

    Args:
      address: "HOST:PORT" or a (host, port) pair: where FlightGear listens
        (``--native-fdm=socket,in,60,,PORT,udp``).
    """

    def __init__(self, address, reference: GeoReference | None = None):
        self.host, self.port = parse_address(address) if isinstance(address, str) else address
        self.reference = GeoReference() if reference is None else reference
        try:
            info = socket.getaddrinfo(self.host, self.port, type=socket.SOCK_DGRAM)[0]
        except socket.gaierror as err:
            raise ValueError(f"--fgfs: cannot resolve host {self.host!r} ({err})") from None
        self._sock = socket.socket(info[0], socket.SOCK_DGRAM)
        self._target = info[4]
        self.sent = 0

    def send(self, values: Mapping) -> None:
        """Pack and send one packet (errors of an unreachable host are ignored: UDP)."""
        try:
            self._sock.sendto(pack(values), self._target)
            self.sent += 1
        except OSError:
            pass

    def send_state(self, position, velocity, quaternion, angular_velocity, **kwargs) -> None:
        """``send(fdm_values(...))`` with this sender's reference."""
        self.send(fdm_values(position, velocity, quaternion, angular_velocity, reference=self.reference, **kwargs))

    def close(self) -> None:
        self._sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def stream_recording(recording, address, *, lane: int = 0, rate: float = 60.0, speed: float = 1.0,
                     reference: GeoReference | None = None, sleep=_time.sleep, clock=_time.monotonic) -> int:
    """Play one lane of a ``Recording`` to FlightGear in real time (blocking); returns the packets sent.

    Positions are interpolated linearly and attitudes by normalised linear interpolation of the
    quaternions between records, at ``rate`` packets per second of wall clock; ``speed`` scales time.
    """
    from .recording import interpolate

    if not (rate > 0 and speed > 0):
        raise ValueError("rate and speed must be > 0")
    from jaxflight.core.atmosphere import ISA

    t = recording.time
    acc = recording.specific_force()[lane]
    isa = ISA()
    ratio = np.asarray(isa.density(recording.position[lane, :, 2]) / isa.density(0.0), np.float64)
    with FlightGearSender(address, reference) as sender:
        start = clock()
        sim_t = float(t[0])
        while True:
            s = interpolate(recording, lane, sim_t)
            f = np.array([np.interp(sim_t, t, acc[:, k]) for k in range(3)])
            sender.send_state(s["position"], s["velocity"], s["quaternion"], s["angular_velocity"],
                              specific_force=f, density_ratio=float(np.interp(sim_t, t, ratio)),
                              stall=float(np.nan_to_num(s.get("stall", 0.0))))
            if sim_t >= t[-1]:
                return sender.sent
            delay = start + sender.sent / rate - clock()
            if delay > 0:
                sleep(delay)
            sim_t = min(float(t[0]) + speed * sender.sent / rate, float(t[-1]))
