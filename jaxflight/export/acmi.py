"""Tacview ACMI 2.2 text files (``FileType=text/acmi/tacview``).

A file is a header, global properties on object ``0`` (``ReferenceTime``, ``ReferenceLongitude``,
``ReferenceLatitude``, title, source), then time frames ``#t`` (seconds after ``ReferenceTime``)
each followed by one line per aircraft: ``ID,T=Lon|Lat|Alt|Roll|Pitch|Yaw`` (+ optional
properties). IDs are hexadecimal (lane + 1; 0 is the global object). Coordinates:

- Lon, Lat [deg] are offsets from ``ReferenceLongitude`` / ``ReferenceLatitude`` (whole degrees,
  as Tacview recommends), written with ``LATLON_DECIMALS`` = 7 decimals (<= 0.6 cm of rounding);
  the flat world is put on the globe by a ``GeoReference`` (``jaxflight.export.geo``), stated in
  the file's ``Comments``.
- Alt [m] above sea level (the reference altitude + world z), ``ALT_DECIMALS`` = 2 decimals.
- Roll (+ right wing down), Pitch (+ nose up), Yaw (true heading, clockwise from north, in
  [0, 360)) [deg], ``ANGLE_DECIMALS`` = 2 decimals: jaxflight's aerospace angles as they are.

``write_acmi`` writes whole recordings; ``AcmiWriter`` streams frames (``jaxflight fly --acmi``).
"""

from __future__ import annotations

import datetime as _dt
import io
import math
from pathlib import Path

import numpy as np

from .geo import GeoReference
from .kinematics import euler

LATLON_DECIMALS = 7
ALT_DECIMALS = 2
ANGLE_DECIMALS = 2
TIME_DECIMALS = 3

#: Tacview colour of each lane outcome (``recording.OUTCOMES``).
OUTCOME_COLORS = {"nominal": "Green", "stall": "Orange", "ground": "Red", "load_factor": "Violet",
                  "nonfinite": "Yellow"}


def _escape(text: str) -> str:
    """A property value: commas escaped with a backslash, newlines removed (ACMI's rules)."""
    return str(text).replace("\\", "\\\\").replace(",", "\\,").replace("\n", " ")


def _iso(t: _dt.datetime) -> str:
    if t.tzinfo is None:
        t = t.replace(tzinfo=_dt.UTC)
    return t.astimezone(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


class AcmiWriter:
    """Writes one ACMI 2.2 text file frame by frame.

    Args:
      file: a path or an open text file.
      reference: ``GeoReference`` of the world origin (default ``GeoReference()``).
      reference_time: UTC time of t = 0 (default: now, to the second).
      title, recorder: global ``Title`` and ``DataRecorder``.

    ``add_object(id, name=..., color=...)`` declares an aircraft (its properties go out with its
    first position), ``frame(t, {id: (position (3,), quaternion (4,)) or (position, quaternion,
    props)})`` writes a time frame, ``remove(t, id)`` takes an object out, ``close()`` finishes.
    Frame times must not decrease.
    """

    def __init__(self, file, *, reference: GeoReference | None = None, reference_time=None, title: str = "",
                 recorder: str = "jaxflight"):
        self.reference = GeoReference() if reference is None else reference
        self.reference_time = reference_time or _dt.datetime.now(_dt.UTC).replace(microsecond=0)
        self._own = not isinstance(file, io.TextIOBase)
        self._f = open(file, "w", encoding="utf-8", newline="\n") if self._own else file  # noqa: SIM115 - closed by close()
        self._pending = {}
        self._last_t = -math.inf
        self.ref_lon = float(round(self.reference.longitude))
        self.ref_lat = float(round(self.reference.latitude))
        r = self.reference
        lines = [
            "FileType=text/acmi/tacview",
            "FileVersion=2.2",
            f"0,ReferenceTime={_iso(self.reference_time)}",
            f"0,ReferenceLongitude={self.ref_lon:g}",
            f"0,ReferenceLatitude={self.ref_lat:g}",
            f"0,DataSource={_escape('jaxflight')}",
            f"0,DataRecorder={_escape(recorder)}",
            f"0,Comments={_escape(f'flat-earth world origin (x = y = z = 0) at latitude {r.latitude:.7f} deg, longitude {r.longitude:.7f} deg, ground altitude {r.altitude:g} m; world x north, y west, z up')}",
        ]
        if title:
            lines.append(f"0,Title={_escape(title)}")
        self._f.write("\n".join(lines) + "\n")

    @staticmethod
    def object_id(lane: int) -> str:
        """The hexadecimal ACMI id of a lane (lane + 1)."""
        return format(int(lane) + 1, "x")

    def add_object(self, oid: str, *, name: str = "aircraft", color: str = "Blue", type: str = "Air+FixedWing",
                   **props) -> None:
        """Declare an object; its properties are written with its next position."""
        allp = {"Name": name, "Type": type, "Color": color, **props}
        self._pending[oid] = ",".join(f"{k}={_escape(v)}" for k, v in allp.items())

    def transform(self, position, quaternion) -> str:
        """The ``T=Lon|Lat|Alt|Roll|Pitch|Yaw`` value of one state (world position [m], quaternion)."""
        lon, lat, alt = self.reference.to_geodetic(np.asarray(position, np.float64))
        roll, pitch, heading = (math.degrees(float(a)) for a in euler(np.asarray(quaternion, np.float64)))
        yaw = heading % 360.0
        if round(yaw, ANGLE_DECIMALS) >= 360.0:
            yaw = 0.0
        d, a, g = LATLON_DECIMALS, ALT_DECIMALS, ANGLE_DECIMALS
        return (f"{float(lon) - self.ref_lon:.{d}f}|{float(lat) - self.ref_lat:.{d}f}|{float(alt):.{a}f}|"
                f"{roll:.{g}f}|{pitch:.{g}f}|{yaw:.{g}f}")

    def frame(self, t: float, objects: dict) -> None:
        """One time frame: t [s] after ``reference_time``; objects: id -> (position, quaternion[, props])."""
        t = float(t)
        if not math.isfinite(t) or t < self._last_t:
            raise ValueError(f"ACMI frame times must be finite and not decrease: {t} after {self._last_t}")
        self._last_t = t
        out = [f"#{t:.{TIME_DECIMALS}f}"]
        for oid, value in objects.items():
            position, quaternion = value[0], value[1]
            props = value[2] if len(value) > 2 else {}
            if not (np.all(np.isfinite(position)) and np.all(np.isfinite(quaternion))):
                continue  # a diverged lane: no position to show
            line = f"{oid},T={self.transform(position, quaternion)}"
            extra = ",".join(f"{k}={_escape(v)}" for k, v in props.items())
            if extra:
                line += "," + extra
            if oid in self._pending:
                line += "," + self._pending.pop(oid)
            out.append(line)
        self._f.write("\n".join(out) + "\n")

    def remove(self, t: float, oid: str) -> None:
        """Remove an object at time t (``-id``)."""
        self._f.write(f"#{float(t):.{TIME_DECIMALS}f}\n-{oid}\n")
        self._last_t = max(self._last_t, float(t))

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        if self._own and not self._f.closed:
            self._f.close()
        elif not self._own:
            self._f.flush()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def write_acmi(path, time, position, quaternion, *, names=None, colors=None, lanes=None,
               reference: GeoReference | None = None, reference_time=None, title: str = "",
               recorder: str = "jaxflight", properties=None) -> Path:
    """Write S recorded aircraft to one ACMI file.

    Args:
      path: output file.
      time: (T,) [s], non-decreasing.
      position: (S, T, 3) (or (T, 3) for one aircraft) world [m].
      quaternion: (S, T, 4) (or (T, 4)) body -> world.
      names, colors: S strings (default "aircraft lane i", "Blue"); lanes: (S,) lane ids for the
        object ids (default 0..S-1).
      properties: optional name -> (S, T) per-frame numeric properties (e.g. ``{"TAS": ...,
        "AOA": ...}`` in Tacview's units: m/s, deg), written with 3 significant decimals.
      reference, reference_time, title, recorder: as for ``AcmiWriter``.
    Returns:
      the path written.
    """
    t = np.asarray(time, np.float64)
    pos = np.asarray(position, np.float64)
    q = np.asarray(quaternion, np.float64)
    if pos.ndim == 2:
        pos, q = pos[None], q[None]
    if pos.ndim != 3 or pos.shape[1:] != (t.size, 3) or q.shape != pos.shape[:2] + (4,):
        raise ValueError(f"write_acmi: position must be (S, T, 3) and quaternion (S, T, 4) with T = {t.size}; "
                         f"got {pos.shape} and {q.shape}")
    s = pos.shape[0]
    lanes = np.arange(s) if lanes is None else np.asarray(lanes)
    names = [f"aircraft lane {int(i)}" for i in lanes] if names is None else list(names)
    colors = ["Blue"] * s if colors is None else list(colors)
    properties = {} if properties is None else {k: np.asarray(v, np.float64) for k, v in properties.items()}
    path = Path(path)
    ids = [AcmiWriter.object_id(i) for i in lanes]
    with AcmiWriter(path, reference=reference, reference_time=reference_time, title=title,
                    recorder=recorder) as w:
        for i in range(s):
            w.add_object(ids[i], name=names[i], color=colors[i])
        for k in range(t.size):
            objs = {}
            for i in range(s):
                props = {name: f"{v[i, k]:.3f}" for name, v in properties.items() if np.isfinite(v[i, k])}
                objs[ids[i]] = (pos[i, k], q[i, k], props)
            w.frame(t[k], objs)
    return path


def write_recording(path, recording, *, reference: GeoReference | None = None, reference_time=None,
                    aircraft_name: str | None = None) -> Path:
    """Write a ``Recording`` (``jaxflight.export.recording``) to an ACMI file, lanes coloured by outcome
    (``OUTCOME_COLORS``), with TAS and AOA where the recording holds airspeed and angle of attack."""
    name = aircraft_name or recording.aircraft or "aircraft"
    outcomes = [recording.outcome(i) for i in range(recording.lanes)]
    names = [f"{name} lane {int(lane)} ({o})" for lane, o in zip(recording.lane, outcomes)]
    props = {}
    if "airspeed" in recording.channels:
        props["TAS"] = recording.channels["airspeed"]
    if "alpha_deg" in recording.channels:
        props["AOA"] = recording.channels["alpha_deg"]
    title = f"jaxflight {recording.kind}: {recording.folder or recording.path}"
    return write_acmi(path, recording.time, recording.position, recording.quaternion, names=names,
                      colors=[OUTCOME_COLORS[o] for o in outcomes], lanes=recording.lane, reference=reference,
                      reference_time=reference_time, title=title, recorder=f"jaxflight {recording.kind}",
                      properties=props)
