"""Flight records: time, controls and (partially) measured outputs, with per-channel noise.

A *flight record* is one manoeuvre flown by one aircraft, sampled uniformly in
time. It holds the pilot controls (the inputs the simulator is driven with)
and any subset of the measured output channels below, each with the standard
deviation of its sensor noise. ``jaxflight.fit`` compares simulated outputs
against them.

Output channels (``OUTPUT_CHANNELS``; aerospace meaning, whatever the internal frame):

=============  ======  ==========================================================
channel        unit    meaning
=============  ======  ==========================================================
airspeed       m/s     speed relative to the air (calm air assumed)
altitude       m       world z of the CG
climb_rate     m/s     world vertical velocity (+ up)
alpha          rad     angle of attack, atan2(w, u) in aerospace body axes
beta           rad     sideslip, asin(v / V) (+ wind from the right)
roll           rad     + right wing down
pitch          rad     + nose up
heading        rad     + nose right, 0 along world +x
p, q, r        rad/s   body rates: roll right, pitch nose-up, yaw nose-right
ax, ay, az     m/s^2   specific force (aero + thrust) / mass, aerospace body axes
                       (x forward, y starboard, z down): an accelerometer at the
                       CG; level flight reads (0, 0, -g)
=============  ======  ==========================================================

Control channels (``CONTROL_CHANNELS``): throttle [0, 1]; aileron, elevator,
rudder, flap [-1, 1], as ``jaxflight.Controls`` (flap may be omitted: 0). A
control sample holds from its time to the next sample (zero-order hold).

File formats (``save_records`` / ``load_records``):

* NPZ (``numpy.savez``; read with ``allow_pickle=False``): one (T,) float array
  per channel, keyed by its name (``time`` [s], the controls, the outputs), and
  for every output channel a scalar ``noise.<channel>`` (its noise standard
  deviation, same unit). Several records in one file: prefix every key with
  the record's name and a slash, ``"<name>/time"``, ``"<name>/noise.pitch"``.
* CSV (one record per file): a header row of channel names (``time`` first),
  one row per sample, and before the header comment lines ``# noise: pitch=0.002,
  airspeed=0.3`` (any number of them) and optionally ``# name: elevator_3211``.

Validation (``validate_record``, called by the loaders and by ``fit``) rejects,
with an error naming the file and the channel: missing ``time`` or controls,
outputs without a noise level, unknown channel names, arrays that are not 1-D of
the length of ``time``, NaN/inf anywhere, time that is not strictly
increasing or not uniformly sampled, and noise levels that are not > 0.
"""

from __future__ import annotations

import csv
import dataclasses
import io as _io
import math
import zipfile
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

from jaxflight.io.fields import FieldError

CONTROL_CHANNELS = ("throttle", "aileron", "elevator", "rudder", "flap")
#: controls that may be left out of a record (filled with 0).
OPTIONAL_CONTROLS = ("flap",)
OUTPUT_CHANNELS = ("airspeed", "altitude", "climb_rate", "alpha", "beta", "roll", "pitch", "heading",
                   "p", "q", "r", "ax", "ay", "az")
#: outputs that are angles: residuals are wrapped to (-pi, pi].
ANGLE_CHANNELS = ("roll", "heading", "alpha", "beta", "pitch")
OUTPUT_UNITS = {"airspeed": "m/s", "altitude": "m", "climb_rate": "m/s", "alpha": "rad", "beta": "rad",
                "roll": "rad", "pitch": "rad", "heading": "rad", "p": "rad/s", "q": "rad/s", "r": "rad/s",
                "ax": "m/s^2", "ay": "m/s^2", "az": "m/s^2"}
#: typical noise of small-aircraft sensors (1 sigma), used by ``simulate_record`` by default.
TYPICAL_NOISE = {"airspeed": 0.3, "altitude": 0.5, "climb_rate": 0.2, "alpha": 0.005, "beta": 0.005,
                 "roll": 0.003, "pitch": 0.003, "heading": 0.005, "p": 0.003, "q": 0.003, "r": 0.003,
                 "ax": 0.05, "ay": 0.05, "az": 0.05}
#: relative tolerance on the spacing of uniformly sampled time.
UNIFORM_TIME_RTOL = 1e-6


class RecordFileError(FieldError):
    """A problem in a flight record; names the file (or record) and the channel."""

    noun = "channel"

    @property
    def channel(self) -> str:
        """The channel (the ``field``) at fault."""
        return self.field


@dataclasses.dataclass(frozen=True)
class FlightRecord:
    """One manoeuvre's data (host side, NumPy float64).

    Attributes:
      time: (T,) sample times [s], strictly increasing and uniform.
      controls: channel -> (T,) control values (all of ``CONTROL_CHANNELS``).
      outputs: channel -> (T,) measured values, any subset of ``OUTPUT_CHANNELS``.
      noise: channel -> () noise standard deviation of each output (its unit).
      name: a label for messages and plots.
    """

    time: np.ndarray
    controls: Mapping[str, np.ndarray]
    outputs: Mapping[str, np.ndarray]
    noise: Mapping[str, float]
    name: str = "record"

    @property
    def dt(self) -> float:
        """Sample interval [s]."""
        return float(self.time[1] - self.time[0])

    @property
    def num_samples(self) -> int:
        return int(self.time.shape[0])

    def controls_array(self) -> np.ndarray:
        """(T, 5) controls in ``CONTROL_CHANNELS`` order."""
        return np.stack([self.controls[c] for c in CONTROL_CHANNELS], axis=-1)

    def replace(self, **changes) -> "FlightRecord":
        return dataclasses.replace(self, **changes)


def validate_record(record: FlightRecord, source: str | None = None) -> FlightRecord:
    """Check a record and return it with float64 arrays (and flap filled with 0 if absent).

    Raises:
      RecordFileError: naming ``source`` (default: the record's name) and the channel.
    """
    src = source or record.name
    if record.time is None:
        raise RecordFileError(src, "time", "missing; give the (T,) sample times [s]")
    time = _as_1d(src, "time", record.time, None)
    n = time.shape[0]
    if n < 2:
        raise RecordFileError(src, "time", f"needs at least 2 samples, got {n}")
    steps = np.diff(time)
    bad = np.nonzero(steps <= 0)[0]
    if bad.size:
        i = int(bad[0]) + 1
        raise RecordFileError(src, "time", f"must be strictly increasing; time[{i}] = {time[i]} follows "
                              f"time[{i - 1}] = {time[i - 1]}")
    dt = (time[-1] - time[0]) / (n - 1)
    worst = int(np.argmax(np.abs(steps - dt)))
    if abs(steps[worst] - dt) > UNIFORM_TIME_RTOL * dt + 1e-12:
        raise RecordFileError(src, "time", f"must be uniformly sampled (mean step {dt:.6g} s, but time[{worst + 1}] - "
                              f"time[{worst}] = {steps[worst]:.6g} s); resample the record to a fixed rate")
    controls = {}
    for name in record.controls:
        if name not in CONTROL_CHANNELS:
            raise RecordFileError(src, name, f"unknown control; controls are {', '.join(CONTROL_CHANNELS)}")
    for name in CONTROL_CHANNELS:
        if name not in record.controls:
            if name in OPTIONAL_CONTROLS:
                controls[name] = np.zeros(n)
                continue
            raise RecordFileError(src, name, "missing control channel; give its (T,) values "
                                  f"(required: {', '.join(c for c in CONTROL_CHANNELS if c not in OPTIONAL_CONTROLS)})")
        controls[name] = _as_1d(src, name, record.controls[name], n)
    if not record.outputs:
        raise RecordFileError(src, "<outputs>", f"no measured output; give at least one of {', '.join(OUTPUT_CHANNELS)}")
    outputs, noise = {}, {}
    for name, values in record.outputs.items():
        if name not in OUTPUT_CHANNELS:
            raise RecordFileError(src, name, f"unknown channel; outputs are {', '.join(OUTPUT_CHANNELS)}, "
                                  f"controls {', '.join(CONTROL_CHANNELS)}")
        outputs[name] = _as_1d(src, name, values, n)
        if name not in record.noise:
            raise RecordFileError(src, name, f"no noise level; give noise.{name} (its 1-sigma sensor noise "
                                  f"[{OUTPUT_UNITS[name]}], > 0)")
        sigma = record.noise[name]
        try:
            sigma = float(np.asarray(sigma, np.float64).reshape(()))
        except (TypeError, ValueError):
            raise RecordFileError(src, name, f"noise level must be one number > 0, got {sigma!r}") from None
        if not (math.isfinite(sigma) and sigma > 0):
            raise RecordFileError(src, name, f"noise level must be finite and > 0, got {sigma}")
        noise[name] = sigma
    for name in record.noise:
        if name not in outputs:
            raise RecordFileError(src, name, "a noise level is given for a channel that has no data; "
                                  "add the channel or drop its noise entry")
    return FlightRecord(time=time, controls=controls, outputs=outputs, noise=noise, name=record.name)


def _as_1d(src: str, name: str, values, n: int | None) -> np.ndarray:
    arr = np.asarray(values)
    if arr.dtype.kind not in "fiu":
        raise RecordFileError(src, name, f"must hold numbers, got dtype {arr.dtype}")
    arr = arr.astype(np.float64)
    if arr.ndim != 1:
        raise RecordFileError(src, name, f"must be a 1-D array of one value per sample, got shape {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise RecordFileError(src, name, f"has {arr.shape[0]} samples but time has {n}; give one value per sample")
    bad = np.nonzero(~np.isfinite(arr))[0]
    if bad.size:
        raise RecordFileError(src, name, f"not finite (NaN or inf) at sample {int(bad[0])} "
                              f"({bad.size} bad samples); drop or fill them before fitting")
    return arr


# ----------------------------------------------------------------------------- files


def save_records(path: str | Path, records: FlightRecord | Sequence[FlightRecord]) -> Path:
    """Write records to ``path`` (.npz: any number; .csv: exactly one). Returns the path."""
    path = Path(path)
    records = [records] if isinstance(records, FlightRecord) else list(records)
    records = [validate_record(r) for r in records]
    if path.suffix.lower() == ".csv":
        if len(records) != 1:
            raise ValueError(f"{path}: a CSV file holds one record, got {len(records)}; use .npz or one file each")
        _save_csv(path, records[0])
        return path
    if path.suffix.lower() != ".npz":
        raise ValueError(f"{path}: unknown record file type; use .npz or .csv")
    arrays = {}
    names = [r.name for r in records]
    if len(set(names)) != len(names):
        raise ValueError(f"{path}: record names must be unique to share one file, got {names}")
    for rec in records:
        prefix = f"{rec.name}/" if len(records) > 1 else ""
        if "/" in rec.name and len(records) > 1:
            raise ValueError(f"record name {rec.name!r} must not contain '/'")
        arrays[prefix + "time"] = rec.time
        for k, v in rec.controls.items():
            arrays[prefix + k] = v
        for k, v in rec.outputs.items():
            arrays[prefix + k] = v
            arrays[f"{prefix}noise.{k}"] = np.float64(rec.noise[k])
        if len(records) == 1:
            arrays["name"] = np.array(rec.name)
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)
    return path


def _save_csv(path: Path, rec: FlightRecord) -> None:
    cols = ["time", *CONTROL_CHANNELS, *rec.outputs]
    data = np.stack([rec.time, *(rec.controls[c] for c in CONTROL_CHANNELS), *rec.outputs.values()], axis=-1)
    with open(path, "w", newline="") as fh:
        fh.write(f"# name: {rec.name}\n")
        fh.write("# noise: " + ", ".join(f"{k}={rec.noise[k]!r}" for k in rec.outputs) + "\n")
        writer = csv.writer(fh)
        writer.writerow(cols)
        for row in data:
            writer.writerow([repr(float(x)) for x in row])


def load_records(path: str | Path) -> list[FlightRecord]:
    """Load and validate the flight record(s) in an .npz or .csv file.

    Raises:
      RecordFileError: a channel is missing, malformed, non-finite, or time is
        not strictly increasing and uniform; the message names the file and channel.
      FileNotFoundError: no such file.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such record file")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return [_load_csv(path)]
    if suffix != ".npz":
        raise RecordFileError(str(path), "<file>", "unknown record file type; use .npz or .csv")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {}
            for key in data.files:
                try:
                    arrays[key] = data[key]
                except ValueError as err:  # object arrays need pickle: refused
                    raise RecordFileError(str(path), key, f"cannot be read without pickle ({err}); "
                                          "store plain numeric arrays") from None
    except (zipfile.BadZipFile, OSError, EOFError) as err:
        raise RecordFileError(str(path), "<file>", f"not a readable .npz file: {err}") from None
    groups: dict[str, dict[str, np.ndarray]] = {}
    for key, value in arrays.items():
        rec, _, chan = key.rpartition("/")
        groups.setdefault(rec, {})[chan] = value
    if "" in groups and len(groups) > 1:
        raise RecordFileError(str(path), sorted(groups[""])[0], "mixes un-prefixed keys with '<record>/' keys; "
                              "prefix every key when a file holds several records")
    default_name = path.stem
    out = []
    for rec_name, channels in groups.items():
        name = rec_name
        if not rec_name:
            name_arr = channels.pop("name", None)
            name = str(name_arr) if name_arr is not None and np.ndim(name_arr) == 0 else default_name
        source = f"{path}" + (f" [{rec_name}]" if rec_name else "")
        out.append(validate_record(_record_from_channels(source, name, channels), source=source))
    return out


def _record_from_channels(source: str, name: str, channels: dict) -> FlightRecord:
    if "time" not in channels:
        raise RecordFileError(source, "time", "missing; give the (T,) sample times [s]")
    controls, outputs, noise = {}, {}, {}
    for key, value in channels.items():
        if key == "time":
            continue
        if key.startswith("noise."):
            noise[key[len("noise."):]] = value
        elif key in CONTROL_CHANNELS:
            controls[key] = value
        elif key in OUTPUT_CHANNELS:
            outputs[key] = value
        else:
            raise RecordFileError(source, key, f"unknown channel; outputs are {', '.join(OUTPUT_CHANNELS)}, "
                                  f"controls {', '.join(CONTROL_CHANNELS)}, noise levels noise.<output>")
    return FlightRecord(time=channels["time"], controls=controls, outputs=outputs, noise=noise, name=name)


def _load_csv(path: Path) -> FlightRecord:
    src = str(path)
    text = path.read_text(encoding="utf-8")
    noise, name, lines = {}, path.stem, []
    for lineno, line in enumerate(text.splitlines(), 1):
        stripped = line.strip()
        if stripped.startswith("#"):
            body = stripped[1:].strip()
            if body.startswith("noise:"):
                for item in body[len("noise:"):].split(","):
                    if not item.strip():
                        continue
                    key, eq, val = item.partition("=")
                    if not eq:
                        raise RecordFileError(src, key.strip() or "<noise>", f"line {lineno}: noise entries are "
                                              "channel=value, e.g. '# noise: pitch=0.002'")
                    try:
                        noise[key.strip()] = float(val)
                    except ValueError:
                        raise RecordFileError(src, key.strip(), f"line {lineno}: noise level {val.strip()!r} "
                                              "is not a number") from None
            elif body.startswith("name:"):
                name = body[len("name:"):].strip() or name
            continue
        if stripped:
            lines.append(line)
    if not lines:
        raise RecordFileError(src, "<header>", "no header row; the first non-comment row names the channels")
    rows = list(csv.reader(_io.StringIO("\n".join(lines))))
    header = [h.strip() for h in rows[0]]
    if len(set(header)) != len(header):
        dup = next(h for h in header if header.count(h) > 1)
        raise RecordFileError(src, dup, "appears twice in the header")
    columns: dict[str, list] = {h: [] for h in header}
    for i, row in enumerate(rows[1:], start=1):
        if len(row) != len(header):
            raise RecordFileError(src, header[min(len(row), len(header) - 1)],
                                  f"data row {i} has {len(row)} fields, the header {len(header)}")
        for h, cell in zip(header, row):
            try:
                columns[h].append(float(cell))
            except ValueError:
                raise RecordFileError(src, h, f"data row {i}: {cell!r} is not a number") from None
    channels = {h: np.asarray(v, np.float64) for h, v in columns.items()}
    for key, sigma in noise.items():
        channels[f"noise.{key}"] = np.float64(sigma)
    return validate_record(_record_from_channels(src, name, channels), source=src)


# ----------------------------------------------------------------------------- measurement model


def wrap_angle(x):
    """Angle(s) wrapped to (-pi, pi] (works on NumPy and JAX arrays)."""
    import jax.numpy as jnp

    return jnp.arctan2(jnp.sin(x), jnp.cos(x))


def measure(aircraft, state, controls, channels: Iterable[str], *, atmosphere=None, wind=None, force_body=None,
            dispersion=None):
    """The output channels of one aircraft in one state (what its sensors would read, noise-free).

    Args:
      aircraft: an ``Aircraft``.
      state: one ``State`` (no batch axes; ``jax.vmap`` for more).
      controls: the ``Controls`` applied at this instant (accelerations depend on them).
      channels: names from ``OUTPUT_CHANNELS``.
      atmosphere, wind: as for ``jaxflight.loads`` (airspeed, alpha and beta are relative to ``wind``).
      force_body: the aerodynamic + thrust force in this state, body frame (x forward,
        y port, z up), 3-tuple or (3,) [N], when the caller has it already (a step's
        ``Diagnostics.force_body``); None computes it (``jaxflight.loads``).
    Returns:
      (C,) array of the channels, in their units (see the module doc).
    """
    import jax.numpy as jnp

    from jaxflight.core.api import loads
    from jaxflight.core.state import euler_from_quaternion
    from jaxflight.core.vecmath import quat_rotate_inverse, unstack

    channels = tuple(channels)
    v_world = state.velocity if wind is None else state.velocity - jnp.asarray(wind)
    u, v, w = quat_rotate_inverse(tuple(state.quaternion[i] for i in range(4)), unstack(v_world))
    # aerospace body axes (x forward, y starboard, z down) from the body frame (x forward, y port, z up)
    v_frd, w_frd = -v, -w
    speed = jnp.sqrt(u * u + v * v + w * w + 1e-12)
    values = {}
    need = set(channels)
    if need & {"roll", "pitch", "heading"}:
        values["roll"], values["pitch"], values["heading"] = euler_from_quaternion(state.quaternion)
    if need & {"ax", "ay", "az"}:
        if force_body is None:
            force_body = loads(aircraft, state, controls, atmosphere=atmosphere, wind=wind,
                               dispersion=dispersion).force_body
        mass = aircraft.mass if dispersion is None or dispersion.mass_scale is None else \
            aircraft.mass * dispersion.mass_scale
        f = jnp.stack([jnp.asarray(x) for x in force_body]) / mass
        values["ax"], values["ay"], values["az"] = f[0], -f[1], -f[2]
    values["airspeed"] = speed
    values["altitude"] = state.position[2]
    values["climb_rate"] = state.velocity[2]
    values["alpha"] = jnp.arctan2(w_frd, u)
    values["beta"] = jnp.arctan2(v_frd, jnp.sqrt(u * u + w_frd * w_frd + 1e-12))
    omega = state.angular_velocity
    values["p"], values["q"], values["r"] = omega[0], -omega[1], -omega[2]
    for c in channels:
        if c not in OUTPUT_CHANNELS:
            raise ValueError(f"unknown output channel {c!r}; use one of {', '.join(OUTPUT_CHANNELS)}")
    return jnp.stack([jnp.asarray(values[c]) for c in channels])


def _simulate_outputs_impl(aircraft, state, u, dt_sub, atmosphere, wind, *, substeps, integrator, channels):
    import jax
    import jax.numpy as jnp

    from jaxflight.core.api import rollout
    from jaxflight.core.state import Controls

    n = u.shape[0]
    sched = Controls(*(jnp.repeat(u[:-1, i], substeps) for i in range(len(CONTROL_CHANNELS))))
    _, traj = rollout(aircraft, state, sched, dt_sub, (n - 1) * substeps, integrator=integrator,
                      record_every=substeps, atmosphere=atmosphere, wind=wind)
    states = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([jnp.asarray(a, b.dtype)[None], b]), state, traj)
    ctrl = Controls(*(u[:, i] for i in range(len(CONTROL_CHANNELS))))
    return jax.vmap(lambda s, c: measure(aircraft, s, c, channels, atmosphere=atmosphere, wind=wind))(
        states.replace(status=None), ctrl)


def _simulate_outputs(*args, **kwargs):
    """Jitted ``_simulate_outputs_impl`` (built on first use: importing this module needs no JAX)."""
    from jaxflight.core.compilation import lazy_jit

    global _SIMULATE_JIT
    if _SIMULATE_JIT is None:
        _SIMULATE_JIT = lazy_jit(_simulate_outputs_impl, static_argnames=("substeps", "integrator", "channels"))
    return _SIMULATE_JIT(*args, **kwargs)


_SIMULATE_JIT = None


def simulate_record(aircraft, state, controls: np.ndarray | Mapping[str, np.ndarray], dt: float, *,
                    channels: Sequence[str] = ("airspeed", "altitude", "roll", "pitch", "p", "q", "r"),
                    noise: Mapping[str, float] | None = None, key=None, seed: int | None = None,
                    substeps: int = 1, integrator: str = "rk4", atmosphere=None, name: str = "simulated",
                    wind=None) -> FlightRecord:
    """Fly ``aircraft`` through a control schedule and record noisy outputs (a synthetic flight record).

    Args:
      aircraft: the (true) ``Aircraft``.
      state: initial ``State`` at time 0.
      controls: (T, 5) array in ``CONTROL_CHANNELS`` order, or a mapping channel -> (T,);
        sample k holds over [k dt, (k+1) dt).
      dt: sample interval [s]; the simulator takes ``substeps`` steps per sample.
      channels: output channels to record.
      noise: channel -> 1-sigma noise (default ``TYPICAL_NOISE``); Gaussian, white.
      key / seed: a ``jax.random`` key or an integer seed for the noise (default seed 0).
      integrator: as for ``jaxflight.rollout``.
      wind: optional (3,) constant world-frame wind [m/s] (the fit assumes calm air).
    Returns:
      a validated ``FlightRecord`` with T samples, times 0, dt, ..., (T-1) dt.
    """
    import jax
    import jax.numpy as jnp

    if isinstance(controls, Mapping):
        controls = np.stack([np.asarray(controls.get(c, np.zeros_like(next(iter(controls.values())))))
                             for c in CONTROL_CHANNELS], axis=-1)
    u = np.asarray(controls, np.float64)
    if u.ndim != 2 or u.shape[1] != len(CONTROL_CHANNELS) or u.shape[0] < 2:
        raise ValueError(f"controls must be (T >= 2, {len(CONTROL_CHANNELS)}) in order {CONTROL_CHANNELS}, "
                         f"got {u.shape}")
    n = u.shape[0]
    channels = tuple(channels)
    noise = dict(TYPICAL_NOISE if noise is None else noise)
    for c in channels:
        if c not in noise:
            raise ValueError(f"no noise level for channel {c!r}")
    dtype = jnp.result_type(float)
    from jaxflight.core.atmosphere import ISA

    atmosphere = ISA() if atmosphere is None else atmosphere
    wind_arr = jnp.zeros(3, dtype) if wind is None else jnp.asarray(wind, dtype)
    clean = _simulate_outputs(aircraft, state.replace(status=jnp.asarray(0, jnp.int32)), jnp.asarray(u, dtype),
                              jnp.asarray(dt / substeps, dtype), atmosphere, wind_arr, substeps=int(substeps),
                              integrator=integrator, channels=channels)
    clean = np.asarray(clean, np.float64)
    if not np.all(np.isfinite(clean)):
        raise ValueError("the simulation diverged (non-finite outputs); use gentler controls or a smaller dt")
    if key is None:
        key = jax.random.PRNGKey(0 if seed is None else seed)
    sig = np.array([noise[c] for c in channels])
    eps = np.asarray(jax.random.normal(key, clean.shape, dtype), np.float64)
    noisy = clean + eps * sig
    time = np.arange(n, dtype=np.float64) * dt
    return validate_record(FlightRecord(
        time=time,
        controls={c: u[:, i].copy() for i, c in enumerate(CONTROL_CHANNELS)},
        outputs={c: noisy[:, i] for i, c in enumerate(channels)},
        noise={c: float(noise[c]) for c in channels},
        name=name,
    ))
