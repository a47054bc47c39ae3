"""``run``: a chunked, sharded, checkpointed Monte Carlo run of one scenario.

N is bounded by time, not memory: lanes are simulated ``chunk_size`` at a
time (default up to 4096 per device), laid over every device of a 1-D
``jax.sharding.Mesh`` (``NamedSharding`` outputs, ``shard_map`` inside), and
each chunk is reduced on the devices to statistics merged on the host. One
host sync per chunk; the next chunk is dispatched before the last one's
results are merged, so the devices do not wait for the host.

Determinism: lane i depends only on (key, i) (``jax.random.fold_in``), so
results are identical for any chunk size and device count (per-lane values,
counts, histograms and extremes bitwise; means and standard deviations to
float rounding, as the summation order changes with the chunking). One
exception, seen with JAX 0.12.1 and not with 0.10.2 or 0.11.2: XLA fuses the
several-device program differently, and a few float32 per-lane values (9 of
3900 in the test) differ by 1 ulp from a one-device run; counts, events and
histograms stayed identical (tests/test_montecarlo.py).

Checkpoint / resume: with ``checkpoint_dir`` the accumulators are written
atomically after every ``checkpoint_every`` chunks; a run started again with
the same arguments resumes from the last finished chunk and ends bitwise
identical to an uninterrupted one (same chunk size and device count; on
another device count the per-lane values, counts and histograms stay
bitwise identical and the moments agree to float rounding).

Several hosts: start every process with the same command after
``jax.distributed.initialize``; ``jax.devices()`` then lists every host's
devices, the mesh spans them all, statistics are replicated everywhere, and
process 0 writes the checkpoints and results (give a shared folder). With the CLI::

    # on each of H hosts, i = 0 .. H-1 (host0 runs process 0):
    jaxflight montecarlo scenario.toml --n 10000000 --seed 1 --out /shared/run1 \\
        --coordinator host0:12345 --num-processes H --process-id i
"""

from __future__ import annotations

import dataclasses
import hashlib
import time
from collections.abc import Callable
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxflight.core.state import STATUS_BITS, STATUS_NAMES
from jaxflight.montecarlo import checkpoint as ckpt
from jaxflight.montecarlo.engine import (
    EVENT_NAMES,
    MAX_INJECT,
    NEVER,
    STAT_FIELDS,
    ChunkLayout,
    LaneModel,
    chunk_kernel,
    make_mesh,
)
from jaxflight.montecarlo.scenario import OUTPUTS, Scenario, load_scenario
from jaxflight.montecarlo.stats import Moments, format_table, wilson_interval

LANES_PER_DEVICE = 4096  #: default lanes per device and chunk (measured fastest on XLA:CPU, see benchmarks)
LANE_ALIGN = 128  #: lanes per device are rounded up to a multiple of this
STATE_COLUMNS = ("x", "y", "z", "vx", "vy", "vz", "qw", "qx", "qy", "qz", "wx", "wy", "wz")


@dataclasses.dataclass
class MonteCarloResult:
    """The outcome of ``run``.

    Attributes:
      scenario: the ``Scenario``; n: lanes; key_data: the run key's raw data.
      outputs: output names (K); units: their units.
      times: (T,) record times [s] (the end of each record interval).
      quantile_levels: (Q,) probabilities of the reported quantiles.
      record: statistics over time of the lanes still flying (not stopped):
        count (T,), mean/std/min/max (T, K), quantiles (T, K, Q), hist (T, K, B+2).
      final: the same at the end over all lanes (a stopped lane at the state
        where it stopped): count (), mean/std/min/max (K,), quantiles (K, Q), hist (K, B+2).
      ranges: (K, 2) histogram ranges; bins: B.
      event_names: (E,); event_counts: (E,) lanes that had each event;
      event_rate, event_ci: (E,), (E, 2) rate and 95 % Wilson interval;
      event_counts_time: (T, E) lanes with each event by each record time;
      event_rate_time, event_ci_time: (T, E), (T, E, 2).
      status_counts: core status bit name -> lanes.
      sample_lanes: (S,) lane ids; sample: (S, T, K) their outputs at the record times;
        sample_state: (T, S, 13) their states (``STATE_COLUMNS``) at the record times;
        sample_events: (S,) their final event bits; sample_status: (S,) their final status bits
        (what ``jaxflight view`` replays).
      finals: None, or per-lane arrays (keep_final=True): lane (N,), obs (N, K),
        events (N,) bits, first_event_time (N, E) [s] (NaN: never), status (N,),
        state (N, 13) position, velocity, quaternion, angular velocity (``STATE_COLUMNS``).
      timing: compile_s, run_s, aircraft_steps, aircraft_steps_per_s, chunk_size, chunks, devices, resumed_chunks.
    """

    scenario: Scenario
    n: int
    key_data: list
    outputs: tuple
    units: tuple
    times: np.ndarray
    quantile_levels: tuple
    record: dict
    final: dict
    ranges: np.ndarray
    bins: int
    event_names: tuple
    event_counts: np.ndarray
    event_rate: np.ndarray
    event_ci: np.ndarray
    event_counts_time: np.ndarray
    event_rate_time: np.ndarray
    event_ci_time: np.ndarray
    status_counts: dict
    sample_lanes: np.ndarray
    sample: np.ndarray
    sample_state: np.ndarray
    sample_events: np.ndarray
    sample_status: np.ndarray
    finals: dict | None
    timing: dict

    # ---------------------------------------------------------------- reporting

    def summary_table(self) -> str:
        """Final statistics of each output and the event rates, as text."""
        q = self.quantile_levels
        headers = ["output", "unit", "mean", "std", "min"] + [f"p{100 * x:g}" for x in q] + ["max"]
        rows = []
        for i, name in enumerate(self.outputs):
            rows.append([name, self.units[i], self.final["mean"][i], self.final["std"][i], self.final["min"][i],
                         *self.final["quantiles"][i], self.final["max"][i]])
        text = format_table(rows, headers)
        ev_rows = [[name, int(self.event_counts[j]), self.event_rate[j], self.event_ci[j, 0], self.event_ci[j, 1]]
                   for j, name in enumerate(self.event_names)]
        for name, count in self.status_counts.items():
            ev_rows.append([f"status:{name}", int(count), count / max(self.n, 1), *wilson_interval(count, self.n)])
        text += "\n\n" + format_table(ev_rows, ["event", "lanes", "rate", "95% low", "95% high"])
        t = self.timing
        text += (f"\n\n{self.n} aircraft x {self.scenario.simulation.steps} steps in {t['run_s']:.2f} s "
                 f"({t['aircraft_steps_per_s'] / 1e6:.2f} M aircraft-steps/s; compile {t['compile_s']:.1f} s; "
                 f"{t['chunks']} chunks of {t['chunk_size']} on {t['devices']} device(s))")
        return text

    def summary(self) -> dict:
        """A JSON-ready summary (final statistics, event rates, timing, the scenario)."""
        final = {name: {"unit": self.units[i], "mean": self.final["mean"][i], "std": self.final["std"][i],
                        "min": self.final["min"][i], "max": self.final["max"][i],
                        "quantiles": dict(zip([f"{x:g}" for x in self.quantile_levels],
                                              self.final["quantiles"][i].tolist()))}
                 for i, name in enumerate(self.outputs)}
        events = {name: {"lanes": int(self.event_counts[j]), "rate": float(self.event_rate[j]),
                         "ci95": [float(self.event_ci[j, 0]), float(self.event_ci[j, 1])]}
                  for j, name in enumerate(self.event_names)}
        return {"scenario": self.scenario.to_dict(), "n": self.n, "key_data": self.key_data, "final": final,
                "events": events, "status": {k: int(v) for k, v in self.status_counts.items()},
                "timing": self.timing, "duration_s": self.scenario.simulation.duration}

    def arrays(self) -> dict:
        """Every array of the result, flat, for ``np.savez``."""
        out = {"times": self.times, "quantile_levels": np.asarray(self.quantile_levels), "ranges": self.ranges,
               "outputs": np.asarray(self.outputs), "event_names": np.asarray(self.event_names),
               "event_counts": self.event_counts, "event_rate": self.event_rate, "event_ci": self.event_ci,
               "event_counts_time": self.event_counts_time, "event_rate_time": self.event_rate_time,
               "event_ci_time": self.event_ci_time, "sample_lanes": self.sample_lanes, "sample": self.sample,
               "sample_time": self.times, "sample_state": self.sample_state, "sample_events": self.sample_events,
               "sample_status": self.sample_status}
        for k, v in self.record.items():
            out[f"record_{k}"] = np.asarray(v)
        for k, v in self.final.items():
            out[f"final_{k}"] = np.asarray(v)
        if self.finals is not None:
            for k, v in self.finals.items():
                out[f"lane_{k}"] = np.asarray(v)
        return out

    def save(self, folder: str | Path) -> dict:
        """Write ``results.npz`` and ``summary.json`` (atomically); returns their paths."""
        folder = Path(folder)
        paths = {"npz": folder / "results.npz", "json": folder / "summary.json"}
        ckpt.save_npz(paths["npz"], self.arrays())
        ckpt.save_json(paths["json"], self.summary())
        return paths


# ---------------------------------------------------------------------------------------------- helpers


def _key(key):
    if isinstance(key, (int, np.integer)):
        return jax.random.key(int(key))
    key = jnp.asarray(key) if not isinstance(key, jax.Array) else key
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        return key
    return jax.random.wrap_key_data(key.astype(jnp.uint32))


def _key_data(key) -> list:
    return [int(x) for x in np.asarray(jax.random.key_data(key)).ravel()]


def _replicated(x, mesh):
    """A host value as a global, replicated jax.Array (needed when the mesh spans several processes)."""
    if jax.process_count() == 1:
        return x
    from jax.sharding import NamedSharding, PartitionSpec

    sharding = NamedSharding(mesh, PartitionSpec())
    if jnp.issubdtype(getattr(x, "dtype", np.float32), jax.dtypes.prng_key):
        data = np.asarray(jax.random.key_data(x))
        arr = jax.make_array_from_callback(data.shape, sharding, lambda idx: data[idx])
        return jax.random.wrap_key_data(arr)
    value = np.asarray(x)
    return jax.make_array_from_callback(value.shape, sharding, lambda idx: value[idx])


def _local(x) -> np.ndarray:
    """A replicated output as NumPy (its local copy on a multi-host run)."""
    return np.asarray(x.addressable_data(0))


def _gather(x) -> np.ndarray:
    """A lane-sharded output as a full NumPy array on every process."""
    if jax.process_count() == 1:
        return np.asarray(x)
    from jax.experimental import multihost_utils

    return np.asarray(multihost_utils.process_allgather(x, tiled=True))


def choose_layout(n: int, devices: int, chunk_size: int | None) -> ChunkLayout:
    """Lanes per device: ``chunk_size / devices`` (given), or the smallest multiple of 128 that
    holds n lanes, capped at ``LANES_PER_DEVICE`` (4096: larger chunks spill the per-lane working
    set out of the caches on XLA:CPU; the benchmark measured 4096 fastest)."""
    if chunk_size is not None:
        chunk_size = int(chunk_size)
        if chunk_size < devices or chunk_size % devices:
            raise ValueError(f"chunk_size ({chunk_size}) must be a positive multiple of the device count ({devices})")
        return ChunkLayout(chunk_size // devices, devices)
    per = min(-(-n // devices), LANES_PER_DEVICE)
    per = -(-per // LANE_ALIGN) * LANE_ALIGN
    return ChunkLayout(per, devices)


_KERNELS: dict = {}


def _aircraft_tag(scenario: Scenario) -> str:
    if scenario.aircraft in ("bourg", "bourg_seed"):
        return scenario.aircraft
    path = Path(scenario.aircraft)
    if not path.is_absolute() and scenario.base_dir:
        path = Path(scenario.base_dir) / path
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return str(path)


def _kernel(scenario: Scenario, layout, mesh, sample):
    """The compiled-once (per process) kernel and lane model of a scenario and layout."""
    k = (scenario.fingerprint(), _aircraft_tag(scenario), layout, tuple(mesh.devices.flat), sample)
    if k not in _KERNELS:
        model = LaneModel(scenario)
        _KERNELS[k] = (model, chunk_kernel(model, layout, mesh, sample), {})
    return _KERNELS[k]


class _Accumulator:
    def __init__(self, model: LaneModel):
        scn = model.scenario
        self.model = model
        K = len(model.outputs)
        rng = np.array([scn.outputs.range_of(n) for n in model.outputs], np.float64)
        self.ranges = rng
        T = model.n_records
        self.rec = Moments((T,), K, scn.outputs.bins, rng[:, 0], rng[:, 1])
        self.fin = Moments((), K, scn.outputs.bins, rng[:, 0], rng[:, 1])
        self.rec_events = np.zeros((T, len(EVENT_NAMES)), np.int64)
        self.fin_events = np.zeros(len(EVENT_NAMES), np.int64)
        self.fin_status = np.zeros(len(STATUS_BITS), np.int64)
        self.sample = np.zeros((0, T, K), np.float32)
        self.sample_lanes = np.zeros((0,), np.int64)
        self.sample_state = np.zeros((T, 0, len(STATE_COLUMNS)), np.float32)
        self.sample_events = np.zeros((0,), np.int64)
        self.sample_status = np.zeros((0,), np.int64)
        self.S = scn.outputs.sample_lanes

    def add(self, out: dict, chunk_index: int, n: int):
        self.rec.add(*(_local(out[f"rec_{f}"]) for f in STAT_FIELDS))
        self.fin.add(*(_local(out[f"fin_{f}"]) for f in STAT_FIELDS))
        self.rec_events += _local(out["rec_events"])
        self.fin_events += _local(out["fin_events"])
        self.fin_status += _local(out["fin_status"])
        if chunk_index == 0 and self.S > 0:
            s = _gather(out["sample"])  # (T, D*S_local, K); device 0's lanes come first
            S = min(self.S, s.shape[1], n)
            self.sample = np.transpose(s[:, :S], (1, 0, 2)).copy()
            self.sample_lanes = np.arange(S, dtype=np.int64)
            self.sample_state = np.asarray(_gather(out["sample_state"])[:, :S], np.float32)
            self.sample_events = np.asarray(_gather(out["events"])[:S], np.int64)
            self.sample_status = np.asarray(_gather(out["status"])[:S], np.int64)

    def state(self) -> dict:
        d = {**self.rec.state("rec_"), **self.fin.state("fin_"), "rec_events": self.rec_events,
             "fin_events": self.fin_events, "fin_status": self.fin_status, "sample": self.sample,
             "sample_lanes": self.sample_lanes, "sample_state": self.sample_state,
             "sample_events": self.sample_events, "sample_status": self.sample_status}
        return d

    def load(self, arrays: dict):
        self.rec.load(arrays, "rec_")
        self.fin.load(arrays, "fin_")
        for k in ("rec_events", "fin_events", "fin_status", "sample", "sample_lanes", "sample_state", "sample_events",
                  "sample_status"):
            setattr(self, k, np.array(arrays[k]))


def _finals_arrays(out: dict, n: int, dt: float) -> dict:
    lane = _gather(out["lane"])
    keep = lane < n
    first = _gather(out["first"])[keep].astype(np.float64)
    first_time = np.where(first == NEVER, np.nan, first * dt)
    return {"lane": lane[keep].astype(np.int64), "obs": _gather(out["obs"])[keep],
            "events": _gather(out["events"])[keep], "first_event_time": first_time,
            "status": _gather(out["status"])[keep], "state": _gather(out["state"])[keep]}


# ---------------------------------------------------------------------------------------------- run


def run(scenario: Scenario | str | Path, n: int, key=0, *, chunk_size: int | None = None, devices=None,
        checkpoint_dir: str | Path | None = None, resume: bool = True, checkpoint_every: int = 1,
        durable: bool = False, keep_final: bool = False, progress: bool | Callable = False,
        inject_nan=None) -> MonteCarloResult:
    """Simulate ``n`` dispersed aircraft of ``scenario`` and return streamed statistics.

    Args:
      scenario: a ``Scenario`` or the path of a scenario TOML file.
      n: number of aircraft (lanes), any size (10 million is fine: memory is
        bounded by the chunk).
      key: an int seed or a JAX PRNG key; lane i uses ``fold_in(key, i)``.
      chunk_size: lanes per chunk (a multiple of the device count); default
        the smallest multiple of 128 lanes per device that holds n, at most 4096 per device.
      devices: devices of the mesh (default ``jax.devices()``, every host's).
      checkpoint_dir: write checkpoints there; with ``resume`` (default), an
        existing checkpoint of the same run is continued. A checkpoint of a
        different run raises ``ValueError``.
      checkpoint_every: chunks between checkpoints.
      durable: fsync checkpoint files (survive power loss, not only a killed process).
      keep_final: also return (and checkpoint) per-lane final states and outputs.
      progress: True for a tqdm bar (aircraft-steps/s), or a callable
        ``progress(chunks_done, total_chunks, aircraft_steps_done)``.
      inject_nan: fault injection for tests, ``(lane_ids, time_s)``: those
        lanes (at most 4) get a NaN velocity at the record containing time_s.
    Returns:
      a ``MonteCarloResult``.
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    n = _checked_lanes(n)
    plan = _plan(scenario, n, _key(key), chunk_size, devices, inject_nan, keep_final)
    acc = _Accumulator(plan.model)
    start_chunk, finals_parts = 0, []
    if checkpoint_dir is not None:
        checkpoint_dir = Path(checkpoint_dir)
        if resume:
            start_chunk, finals_parts = _resume(checkpoint_dir, plan.meta, acc, keep_final)
    compiled, compile_s = _compiled(plan)
    sink = _ChunkSink(plan, acc, checkpoint_dir, checkpoint_every, durable, keep_final, finals_parts,
                      _progress_reporter(progress, plan, start_chunk))
    t_run = time.perf_counter()
    _stream_chunks(compiled, plan, start_chunk, sink.take)
    run_s = time.perf_counter() - t_run
    sink.close()
    timing = _timing(plan, start_chunk, compile_s, run_s)
    return _result(scenario, n, plan.key_data, plan.model, acc, finals_parts if keep_final else None, timing)


def _checked_lanes(n) -> int:
    """``n`` as an int, refused (ValueError) outside 1 .. the int32 lane index."""
    n = int(n)
    if n < 1:
        raise ValueError(f"n must be >= 1 aircraft, got {n}")
    if n >= 2**31 - 2**24:
        raise ValueError(f"n = {n} exceeds the int32 lane index; split the run over several keys")
    return n


def _injection(inject_nan) -> np.ndarray:
    """The kernel's fault-injection vector: (MAX_INJECT + 1,) float32 lane ids (-1: none), then the time [s]."""
    inject = np.full(MAX_INJECT + 1, -1.0, np.float32)
    if inject_nan is not None:
        lanes, t_inj = inject_nan
        lanes = list(lanes)[:MAX_INJECT]
        inject[:len(lanes)] = lanes
        inject[MAX_INJECT] = float(t_inj)
    return inject


@dataclasses.dataclass
class _Plan:
    """What one run flies: the scenario's kernel on its layout, every chunk's arguments, its checkpoint identity."""

    scenario: Scenario
    n: int
    model: LaneModel
    fn: Callable
    executables: dict
    mesh: object
    chunk: int
    total_chunks: int
    devices: int
    key: object  # the run key, replicated over the mesh
    key_data: list
    n_arg: object
    inject: object
    meta: dict  # what a checkpoint must match to be resumed

    def start_of(self, c: int):
        """The first lane of chunk ``c``, as the kernel's replicated int32 argument."""
        return _replicated(jnp.int32(c * self.chunk), self.mesh)

    @property
    def steps_per_lane(self) -> int:
        return self.scenario.simulation.steps


def _plan(scenario: Scenario, n: int, key, chunk_size, devices, inject_nan, keep_final: bool) -> _Plan:
    """The layout, the (cached) kernel and the replicated chunk arguments of a run."""
    mesh = make_mesh(devices)
    D = mesh.devices.size
    layout = choose_layout(n, D, chunk_size)
    chunk = layout.chunk
    total_chunks = -(-n // chunk)
    sample = min(scenario.outputs.sample_lanes, layout.per_device)
    model, fn, executables = _kernel(scenario, layout, mesh, sample)
    key_data = _key_data(key)
    inject = _replicated(jnp.asarray(_injection(inject_nan)), mesh)
    meta = {"fingerprint": scenario.fingerprint(), "n": n, "key_data": key_data, "chunk_size": chunk,
            "keep_final": bool(keep_final), "total_chunks": total_chunks,
            "inject": [float(x) for x in np.asarray(inject)]}
    return _Plan(scenario=scenario, n=n, model=model, fn=fn, executables=executables, mesh=mesh, chunk=chunk,
                 total_chunks=total_chunks, devices=D, key=_replicated(key, mesh), key_data=key_data,
                 n_arg=_replicated(jnp.int32(n), mesh), inject=inject, meta=meta)


#: Fields a checkpoint must share with the run that resumes it.
_RESUME_FIELDS = ("fingerprint", "n", "key_data", "chunk_size", "keep_final", "inject")


def _resume(checkpoint_dir: Path, meta_run: dict, acc: _Accumulator, keep_final: bool):
    """(chunks already done, their per-lane finals) from the checkpoint in ``checkpoint_dir`` (0, [] if none).

    Loads the accumulators into ``acc``; a checkpoint of another run raises ``ValueError``.
    """
    found = ckpt.load_checkpoint(checkpoint_dir)
    if found is None:
        return 0, []
    meta, arrays = found
    for field in _RESUME_FIELDS:
        if meta.get(field) != meta_run[field]:
            raise ValueError(f"{checkpoint_dir}: the checkpoint there is of another run ({field} differs: "
                             f"{meta.get(field)!r} vs {meta_run[field]!r}); use another folder or resume=False")
    acc.load(arrays)
    start_chunk = int(meta["chunks_done"])
    finals = [ckpt.load_npz(ckpt.finals_path(checkpoint_dir, c)) for c in range(start_chunk)] if keep_final else []
    return start_chunk, finals


def _compiled(plan: _Plan):
    """(the compiled chunk kernel, seconds spent compiling it now: 0 when this process has it already)."""
    t0 = time.perf_counter()
    if "exe" not in plan.executables:
        plan.executables["exe"] = plan.fn.lower(plan.key, plan.start_of(0), plan.n_arg, plan.inject).compile()
    return plan.executables["exe"], time.perf_counter() - t0


def _progress_reporter(progress, plan: _Plan, start_chunk: int):
    """``(update(done, lanes_in_chunk), close())`` for ``progress``: a tqdm bar (True), a callable, or nothing."""
    steps = plan.steps_per_lane
    if progress is True:
        from tqdm.auto import tqdm

        bar = tqdm(total=plan.n * steps, unit="aircraft-steps", unit_scale=True, smoothing=0.3,
                   desc=f"montecarlo {plan.scenario.name}", initial=min(start_chunk * plan.chunk, plan.n) * steps)
        return (lambda done, lanes: bar.update(lanes * steps)), bar.close
    if callable(progress):
        return (lambda done, lanes: progress(done, plan.total_chunks, min(done * plan.chunk, plan.n) * steps)), \
            (lambda: None)
    return (lambda done, lanes: None), (lambda: None)


class _ChunkSink:
    """What happens to each finished chunk on the host: merged into the accumulators, its finals kept,
    the checkpoint written every ``checkpoint_every`` chunks (process 0 only), the progress reported."""

    def __init__(self, plan: _Plan, acc: _Accumulator, checkpoint_dir, checkpoint_every: int, durable: bool,
                 keep_final: bool, finals_parts: list, reporter):
        self.plan, self.acc, self.dir, self.every, self.durable = plan, acc, checkpoint_dir, checkpoint_every, durable
        self.keep_final, self.finals_parts = keep_final, finals_parts
        self.update, self.close = reporter
        self.writer = jax.process_index() == 0

    def take(self, c: int, out: dict):
        plan = self.plan
        self.acc.add(out, c, plan.n)
        if self.keep_final:
            part = _finals_arrays(out, plan.n, plan.model.dt)
            self.finals_parts.append(part)
            if self.dir is not None and self.writer:
                ckpt.save_npz(ckpt.finals_path(self.dir, c), part, self.durable)
        done = c + 1
        if self.dir is not None and self.writer and (done % self.every == 0 or done == plan.total_chunks):
            ckpt.save_checkpoint(self.dir, dict(plan.meta, chunks_done=done), self.acc.state(), self.durable)
        self.update(done, min(plan.chunk, plan.n - c * plan.chunk))


def _stream_chunks(compiled, plan: _Plan, start_chunk: int, take) -> None:
    """Run chunks ``start_chunk ..`` in order, ``take(c, out)`` on each; chunk c + 1 is dispatched before
    chunk c's results are taken, so the devices do not wait for the host."""
    def run(c):
        return compiled(plan.key, plan.start_of(c), plan.n_arg, plan.inject)

    pending = (start_chunk, run(start_chunk)) if start_chunk < plan.total_chunks else None
    while pending is not None:
        c, out = pending
        nxt = c + 1
        pending = (nxt, run(nxt)) if nxt < plan.total_chunks else None
        take(c, out)


def _timing(plan: _Plan, start_chunk: int, compile_s: float, run_s: float) -> dict:
    """The result's timing dict (the lanes of resumed chunks are not counted as run)."""
    lanes_run = max(plan.n - start_chunk * plan.chunk, 0)
    steps = lanes_run * plan.steps_per_lane
    return {"compile_s": compile_s, "run_s": run_s, "aircraft_steps": steps,
            "aircraft_steps_per_s": steps / max(run_s, 1e-9), "chunk_size": plan.chunk,
            "chunks": plan.total_chunks, "devices": plan.devices, "resumed_chunks": start_chunk,
            "processes": jax.process_count()}


def _result(scenario, n, key_data, model, acc: _Accumulator, finals_parts, timing) -> MonteCarloResult:
    qs = tuple(scenario.outputs.quantiles)
    T = model.n_records
    times = (np.arange(T) + 1) * model.record_every * model.dt
    rec = acc.rec
    record = {"count": rec.count, "n": rec.n, "mean": rec.average, "std": rec.std, "min": rec.min, "max": rec.max,
              "quantiles": rec.quantiles(qs), "hist": rec.hist}
    fin = acc.fin
    final = {"count": fin.count, "n": fin.n, "mean": fin.average, "std": fin.std, "min": fin.min, "max": fin.max,
             "quantiles": fin.quantiles(qs), "hist": fin.hist}
    ev = acc.fin_events
    lo, hi = wilson_interval(ev, n)
    lo_t, hi_t = wilson_interval(acc.rec_events, n)
    finals = None
    if finals_parts is not None:
        finals = {k: np.concatenate([p[k] for p in finals_parts]) for k in finals_parts[0]} if finals_parts else {}
    status_counts = {STATUS_NAMES[bit]: int(acc.fin_status[i]) for i, bit in enumerate(STATUS_BITS)}
    return MonteCarloResult(
        scenario=scenario, n=n, key_data=key_data, outputs=model.outputs,
        units=tuple(OUTPUTS[o][0] for o in model.outputs), times=times, quantile_levels=qs, record=record,
        final=final, ranges=acc.ranges, bins=scenario.outputs.bins, event_names=EVENT_NAMES, event_counts=ev,
        event_rate=ev / n, event_ci=np.stack([lo, hi], -1), event_counts_time=acc.rec_events,
        event_rate_time=acc.rec_events / n, event_ci_time=np.stack([lo_t, hi_t], -1), status_counts=status_counts,
        sample_lanes=acc.sample_lanes, sample=acc.sample, sample_state=acc.sample_state,
        sample_events=acc.sample_events, sample_status=acc.sample_status, finals=finals, timing=timing)


__all__ = ["STATE_COLUMNS", "MonteCarloResult", "choose_layout", "run"]
