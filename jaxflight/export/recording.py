"""Recorded flights read back from ``jaxflight simulate`` and ``jaxflight montecarlo`` output folders.

A ``Recording`` is what the replay viewer, the Tacview writer and the FlightGear streamer need:
per lane, the rigid-body state at the record times, the lane's events and status, and whatever
extra channels (airspeed, angle of attack, stall, load factor) the folder holds.

- ``jaxflight simulate`` folders: ``trajectory.npz`` with (lanes, records) columns x, y,
  altitude [m], vx, vy, vz [m/s], roll_deg, pitch_deg, heading_deg [deg], p, q, r [rad/s],
  airspeed [m/s], alpha_deg [deg], stall, status, and time (records,) [s].
- ``jaxflight montecarlo`` folders: ``results.npz`` with the sampled lanes' ``sample_lane`` (S,)
  (``sample_lanes`` as ``jaxflight.montecarlo`` writes it),
  ``sample_time`` (T,) [s], ``sample_state`` (T, S, 13) float32 (position xyz world [m], velocity
  xyz world [m/s], quaternion wxyz body -> world, body rates pqr [rad/s]), ``sample_events`` (S,)
  event bits (``jaxflight.montecarlo.EVENT_BITS``) and ``sample_status`` (S,) status bits;
  the sampled outputs ``sample`` (S, T', K) named by ``outputs`` at ``times`` (T',) become channels.

Files are read with ``np.load(..., allow_pickle=False)``; anything else raises ``ResultsError``
with the file, the key and what was expected.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from jaxflight.core import status as codes

from .kinematics import specific_force_body

#: Lane outcomes, most severe first (a lane with several events shows the first); values and
#: messages: ``jaxflight.core.status.OUTCOMES``.
OUTCOMES = tuple(c.name for c in reversed(codes.OUTCOMES))


class ResultsError(ValueError):
    """A path that is not a jaxflight results folder (or file), or one with bad contents."""


@dataclass(frozen=True)
class Recording:
    """Recorded states of S lanes at T times (lanes first).

    Attributes:
      kind: "simulate" or "montecarlo"; path: the file read.
      time: (T,) [s], increasing.
      lane: (S,) lane ids (as in the run).
      position: (S, T, 3) world [m]; velocity: (S, T, 3) world, relative to the ground [m/s];
      quaternion: (S, T, 4) body -> world (w, x, y, z), sign-continuous in time;
      angular_velocity: (S, T, 3) body (p, q, r) [rad/s].
      events: (S,) event bits (``jaxflight.montecarlo.EVENT_BITS``); status: (S,) core status bits.
      channels: name -> (S, T) float arrays recorded besides the state (``airspeed`` [m/s],
        ``alpha_deg`` [deg], ``stall`` (0/1), ``load_factor`` [g], ...); NaN where unknown.
      aircraft: the aircraft the run flew, as the CLI names it ("bourg", a path), if known.
      folder: the results folder.
    """

    kind: str
    path: Path
    time: np.ndarray
    lane: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    quaternion: np.ndarray
    angular_velocity: np.ndarray
    events: np.ndarray
    status: np.ndarray
    channels: dict = field(default_factory=dict)
    aircraft: str | None = None
    folder: Path | None = None

    @property
    def lanes(self) -> int:
        """S."""
        return int(self.position.shape[0])

    def event_names(self, index: int) -> list:
        """Names of the events lane ``index`` (0..S-1) had."""
        bits = int(self.events[index])
        return [c.name for c in codes.EVENTS if bits & c.value]

    def outcome(self, index: int) -> str:
        """The lane's outcome, one of ``OUTCOMES`` (the most severe event; "nonfinite" also for a
        non-zero core status)."""
        names = set(self.event_names(index))
        if int(self.status[index]) != 0:
            names.add("nonfinite")
        return next((o for o in OUTCOMES if o in names), "nominal")

    def specific_force(self) -> np.ndarray:
        """(S, T, 3) body-axis specific force [m/s^2] from the recorded velocities (see ``kinematics``)."""
        return specific_force_body(self.time, self.velocity, self.quaternion)


def _continuous(q: np.ndarray) -> np.ndarray:
    """Quaternions (S, T, 4) with signs flipped so consecutive ones have a non-negative dot product."""
    q = np.array(q, dtype=np.float64)
    for k in range(1, q.shape[1]):
        flip = np.sum(q[:, k] * q[:, k - 1], axis=-1) < 0
        q[flip, k] *= -1.0
    return q


def _load_npz(path: Path) -> dict:
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except (OSError, ValueError) as err:
        raise ResultsError(f"{path}: not a readable .npz file ({err})") from None


def _need(data: dict, path: Path, key: str, shape: tuple, what: str) -> np.ndarray:
    """data[key] with the given shape (None: any size), else a ResultsError saying what is expected."""
    if key not in data:
        raise ResultsError(f"{path}: no {key!r} ({what}); keys found: {', '.join(sorted(data)) or 'none'}")
    arr = np.asarray(data[key])
    if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
        want = "(" + ", ".join("?" if s is None else str(s) for s in shape) + ")"
        raise ResultsError(f"{path}: {key!r} has shape {arr.shape}, expected {want} ({what})")
    if arr.dtype.kind not in "biuf":
        raise ResultsError(f"{path}: {key!r} has dtype {arr.dtype}, expected numbers ({what})")
    return arr


def _check_time(t: np.ndarray, path: Path, key: str) -> np.ndarray:
    t = np.asarray(t, dtype=np.float64)
    if t.size == 0 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ResultsError(f"{path}: {key!r} must be non-empty, finite and increasing [s]")
    return t


def read_simulate(path: str | Path) -> Recording:
    """A ``jaxflight simulate`` ``trajectory.npz`` (see the module doc)."""
    path = Path(path)
    data = _load_npz(path)
    t = _check_time(_need(data, path, "time", (None,), "record times [s]"), path, "time")
    x = _need(data, path, "x", (None, t.size), "world x [m] per lane and record")
    shape = (x.shape[0], t.size)
    cols = {k: _need(data, path, k, shape, "per lane and record").astype(np.float64)
            for k in ("x", "y", "altitude", "vx", "vy", "vz", "roll_deg", "pitch_deg", "heading_deg", "p", "q", "r")}
    from jaxflight.core.state import quaternion_from_euler

    q = np.asarray(quaternion_from_euler(np.radians(cols["roll_deg"]), np.radians(cols["pitch_deg"]),
                                            np.radians(cols["heading_deg"])), dtype=np.float64)
    channels = {}
    for k in ("airspeed", "alpha_deg", "stall"):
        if k in data and np.shape(data[k]) == shape:
            channels[k] = np.asarray(data[k], dtype=np.float64)
    status_col = np.asarray(data["status"]).astype(np.int64) if np.shape(data.get("status")) == shape else None
    status = np.bitwise_or.reduce(status_col, axis=1) if status_col is not None else np.zeros(shape[0], np.int64)
    bits = {c.name: c.value for c in codes.EVENTS}
    events = np.where(np.min(cols["altitude"], axis=1) <= 0.0, bits["ground"], 0)
    if "stall" in channels:
        events = events | np.where(np.any(channels["stall"] > 0.5, axis=1), bits["stall"], 0)
    events = events | np.where(status != 0, bits["nonfinite"], 0)
    stack = lambda *names: np.stack([cols[n] for n in names], axis=-1)
    return Recording(kind="simulate", path=path, time=t, lane=np.arange(shape[0]),
                     position=stack("x", "y", "altitude"), velocity=stack("vx", "vy", "vz"),
                     quaternion=_continuous(q), angular_velocity=stack("p", "q", "r"),
                     events=events.astype(np.int64), status=status, channels=channels, folder=path.parent)


def read_montecarlo(path: str | Path) -> Recording:
    """The sampled lanes of a ``jaxflight montecarlo`` ``results.npz`` (see the module doc)."""
    path = Path(path)
    data = _load_npz(path)
    if "sample_state" not in data:
        raise ResultsError(f"{path}: no sampled lane states ('sample_state'); this results.npz was written by a "
                           "jaxflight montecarlo that did not record them: run jaxflight montecarlo again")
    t = _check_time(_need(data, path, "sample_time", (None,), "record times of the sampled lanes [s]"), path,
                    "sample_time")
    state = _need(data, path, "sample_state", (t.size, None, 13),
                  "(T, S, 13): position, velocity, quaternion wxyz, body rates").astype(np.float64)
    s = state.shape[1]
    if s == 0:
        raise ResultsError(f"{path}: 'sample_state' holds no lanes (S = 0): run with outputs.sample_lanes > 0")
    lane_key = "sample_lane" if "sample_lane" in data or "sample_lanes" not in data else "sample_lanes"
    lane = _need(data, path, lane_key, (s,), "lane ids of the sampled lanes").astype(np.int64)
    events = _need(data, path, "sample_events", (s,), "event bits of the sampled lanes").astype(np.int64)
    status = _need(data, path, "sample_status", (s,), "status bits of the sampled lanes").astype(np.int64)
    st = np.transpose(state, (1, 0, 2))  # (S, T, 13)
    q = st[..., 6:10]
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    q = np.where(norm > 0, q / np.where(norm > 0, norm, 1.0), np.array([1.0, 0.0, 0.0, 0.0]))
    channels = {}
    if "sample" in data and "outputs" in data and "times" in data:
        sample, names, times = np.asarray(data["sample"]), np.asarray(data["outputs"]), np.asarray(data["times"])
        if sample.ndim == 3 and sample.shape[0] == s and sample.shape[2] == names.size and \
                sample.shape[1] == times.size and times.size > 0 and names.dtype.kind in "US":
            for k, name in enumerate(names.tolist()):
                channels[str(name)] = np.stack([np.interp(t, times, sample[i, :, k], left=np.nan, right=np.nan)
                                                for i in range(s)])
    aircraft = None
    scenario = path.parent / "scenario.toml"
    if scenario.exists():
        try:
            import tomllib

            aircraft = str(tomllib.loads(scenario.read_text()).get("aircraft", "")) or None
        except (OSError, ValueError):
            aircraft = None
    return Recording(kind="montecarlo", path=path, time=t, lane=lane, position=st[..., 0:3], velocity=st[..., 3:6],
                     quaternion=_continuous(q), angular_velocity=st[..., 10:13], events=events, status=status,
                     channels=channels, aircraft=aircraft, folder=path.parent)


def load_recording(path: str | Path) -> Recording:
    """The recording in a results folder (or file): ``results.npz`` (montecarlo) or ``trajectory.npz`` (simulate)."""
    path = Path(path)
    if not path.exists():
        raise ResultsError(f"{path}: no such file or folder (give a jaxflight simulate or montecarlo output folder)")
    if path.is_dir():
        if (path / "results.npz").exists():
            return read_montecarlo(path / "results.npz")
        if (path / "trajectory.npz").exists():
            return read_simulate(path / "trajectory.npz")
        raise ResultsError(f"{path}: not a jaxflight results folder: it has neither results.npz (jaxflight "
                           "montecarlo) nor trajectory.npz (jaxflight simulate)")
    data_keys = set(_load_npz(path))
    if "sample_state" in data_keys or "event_names" in data_keys:
        return read_montecarlo(path)
    if {"x", "altitude", "time"} <= data_keys:
        return read_simulate(path)
    raise ResultsError(f"{path}: neither a jaxflight montecarlo results.npz nor a simulate trajectory.npz "
                       f"(keys: {', '.join(sorted(data_keys)) or 'none'})")


def interpolate(recording: Recording, index: int, t: float) -> dict:
    """Lane ``index``'s state at time t [s] (clamped to the recording): linear in position, velocity and
    rates, normalised-linear in the quaternion; channels linear (``stall`` as recorded at the earlier record)."""
    times = recording.time
    t = float(np.clip(t, times[0], times[-1]))
    k = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, max(times.size - 2, 0)))
    if times.size == 1:
        w, k1 = 0.0, 0
    else:
        w, k1 = (t - times[k]) / (times[k + 1] - times[k]), k + 1
    lerp = lambda a: (1 - w) * a[index, k] + w * a[index, k1]
    q = lerp(recording.quaternion)
    q = q / np.linalg.norm(q)
    out = {"position": lerp(recording.position), "velocity": lerp(recording.velocity), "quaternion": q,
           "angular_velocity": lerp(recording.angular_velocity)}
    for name, values in recording.channels.items():
        out[name] = values[index, k] if name == "stall" else lerp(values)
    return out
