"""Parameter fitting: identify aircraft parameters from flight records through the simulator.

``fit(aircraft, records, free=...)`` adjusts the chosen parameters of an
element-based aircraft so that simulated outputs match measured ones, by
weighted least squares over *multiple-shooting segments*:

* each record is cut into segments of ``segment_length`` samples; the state at
  the start of every segment, z = (h, u, v, w, roll, pitch, heading, p, q, r)
  (altitude [m], body-frame velocity [m/s] and rates [rad/s] in the library's
  body axes x fwd / y port / z up, aerospace Euler angles [rad]), is an extra
  free variable, initialised from the measurements at that sample;
* residuals are (simulated - measured) / noise for every measured sample and
  channel (angles wrapped), plus continuity residuals (state at the end of
  segment j minus z of segment j + 1) / ``continuity_sigma``, plus priors
  (parameter - nominal) / prior sigma;
* every segment flies the nominal aircraft with a ``Dispersion`` of the free
  values (``fit_parameters.flown_model``): the tables stay shared by all
  segments and perturbations, and the fitted ``Aircraft`` is built from its
  elements once, at the end (``apply_values``);
* all segments of all records are simulated at once (``jax.vmap``); the
  Jacobian of each segment with respect to the aircraft parameters and its own
  initial state comes from ``jax.jacfwd`` through the rollout, and the normal
  equations J^T W J, J^T W r are assembled from the per-segment blocks;
* optimisation: a few Gauss-Newton steps on the segment states alone, then
  Adam (optax) on everything with relaxed continuity, then Levenberg-Marquardt
  (default) or L-BFGS (``optax.lbfgs``) to the optimum; bounds are enforced by
  projection after every step;
* uncertainties: the Gauss-Newton covariance (J^T W J)^-1 at the optimum
  (priors included), marginal block of the aircraft parameters. It assumes
  the stated noise levels are right and the model class is correct; with
  ``covariance_scale="residual"`` it is multiplied by the reduced chi^2.

Free parameters (``free=`` names; natural units as reported in ``FitResult.params``):

===============  ===========  ===================================================================
name             per          meaning
===============  ===========  ===================================================================
cl_scale         group        multiplier on C_L of the group's tables (all angles and flap states)
cd_scale         group        multiplier on C_D
cl_offset        group        added to C_L (not for symmetric tables, whose C_L is odd)
cd_offset        group        added to C_D
cl_table         group/knot   added to each C_L table value (``table_states``, real breakpoints)
cd_table         group/knot   added to each C_D table value
incidence        group        added to the elements' incidence [rad]
control_gain     control      multiplier on each control's deflection/rotation mix
thrust           -            max_thrust [N]
mass             -            total mass [kg]: all element masses and local inertias scale together
cg               x, y, z      centre of gravity, design frame [m]: moves the mass-only ("ballast")
                              element, so aerodynamic geometry stays put
inertia          xx, yy, zz   diagonal of the inertia tensor about the CG [kg m^2]: changes the
                              ballast element's local inertia
tables           (alias)      cl_scale + cd_scale
===============  ===========  ===================================================================

*Groups* collect elements that share a parameter: ``groups="auto"`` joins
mirror pairs by name ("port aileron" + "starboard aileron" -> "aileron"),
``"element"`` gives each element its own, or pass a mapping
``{"wing": ["port aileron", ...], "tail": [4, 5]}`` (names or indices).
Elements without aerodynamic force are left out of table and incidence groups.

Layout: ``fit_parameters`` (kinds, groups, blocks, applying values),
``fit_segments`` (segment states, the segments and the normal equations),
``fit_optimisers`` (LM, Adam, L-BFGS) and this module (``fit`` and ``FitResult``).

The simulator is run in float64 (``jax.enable_x64``) whatever the caller's
setting; the fitted aircraft comes back in the caller's default dtype. Calm
air and the ISA atmosphere (or ``atmosphere=``) are assumed.
"""

from __future__ import annotations

import dataclasses
import math
import time as _time
from typing import Mapping, NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxflight.core.aircraft import Aircraft
from jaxflight.core.atmosphere import ISA
from jaxflight.identification.fit_optimisers import adam, lbfgs, levenberg_marquardt, progress_bar
from jaxflight.identification.fit_parameters import (
    ALIASES,
    DEFAULT_BOUNDS,
    DEFAULT_PRIOR,
    FREE_KINDS,
    FitError,
    apply_parameters,
    apply_values,
    ballast_index,
    element_groups,
    make_blocks,
    parse_free,
)
from jaxflight.identification.fit_segments import (
    CONTINUITY_SIGMA,
    FD_STEP,
    STATE_NAMES,
    STATE_PRIOR_SIGMA,
    STATE_SCALE,
    FitConfig,
    normal_equations,
    segments,
    state_from_z,
    z_from_state,
)
from jaxflight.identification.records import ANGLE_CHANNELS, OUTPUT_CHANNELS, FlightRecord, validate_record


@dataclasses.dataclass
class FitResult:
    """Outcome of ``fit``.

    Attributes:
      aircraft: the fitted ``Aircraft``.
      params: label -> fitted value (natural units; see the module doc).
      nominal: label -> starting (prior mean) value.
      std: label -> 1-sigma uncertainty (Gauss-Newton, marginal).
      covariance: (P, P) covariance of the aircraft parameters, ``labels`` order.
      labels: parameter labels, e.g. "cl_scale[aileron]", "mass", "cg_x".
      loss_history: cost (sum of squared weighted residuals, priors and continuity included) per iteration.
      phase_history: phase name ("states", "adam", "lm", "lbfgs") of each loss_history entry.
      chi2: measurement part of the final cost; dof: measured samples - free variables.
      chi2_per_channel: channel -> its share of chi2.
      rms_residual: channel -> RMS of (simulated - measured) [channel unit], all records.
      predictions: per record, channel -> (T,) simulated output at the fit.
      records: the (validated) records fitted.
      segment_states: (S, 10) fitted segment initial states z (natural units).
      converged: the final phase met its tolerance.
      seconds: wall time of the fit (compilation included).
      message: a short status line.
    """

    aircraft: Aircraft
    params: dict
    nominal: dict
    std: dict
    covariance: np.ndarray
    labels: tuple
    loss_history: list
    phase_history: list
    chi2: float
    dof: int
    chi2_per_channel: dict
    rms_residual: dict
    predictions: list
    records: list
    segment_states: np.ndarray
    converged: bool
    seconds: float
    message: str = ""

    def summary(self) -> str:
        """A table of parameters: nominal, fitted, 1-sigma, change."""
        lines = [f"{'parameter':34s} {'nominal':>12s} {'fitted':>12s} {'1-sigma':>10s} {'change':>8s}"]
        for k in self.labels:
            nom, val, sd = self.nominal[k], self.params[k], self.std[k]
            rel = f"{(val - nom) / abs(nom) * 100:7.2f}%" if abs(nom) > 1e-9 else f"{'-':>8s}"
            lines.append(f"{k:34s} {nom:12.6g} {val:12.6g} {sd:10.3g} {rel}")
        lines.append(f"chi2 = {self.chi2:.1f} for {self.dof} dof (reduced {self.chi2 / max(self.dof, 1):.3f}); "
                     f"{self.message}")
        return "\n".join(lines)


def fit(aircraft: Aircraft, records: FlightRecord | Sequence[FlightRecord], free="tables", *, groups="auto",
        priors: Mapping | None = None, bounds: Mapping | None = None, segment_length: int = 40, substeps: int = 2,
        integrator: str = "euler", adam_steps: int = 100, adam_lr: float = 0.01, finisher: str = "lm",
        finish_steps: int = 30, state_steps: int = 3, tol: float = 1e-9, continuity_sigma=None,
        adam_continuity_factor: float = 100.0, covariance_scale: str = "noise", table_states=("neutral",),
        atmosphere=None, state_defaults: Mapping | None = None, jacobian: str = "central",
        progress: bool | None = None) -> FitResult:
    """Fit the ``free`` parameters of ``aircraft`` to flight ``records``.

    Args:
      aircraft: the nominal ``Aircraft`` (starting point and prior mean).
      records: ``FlightRecord``(s) (``jaxflight.identification.records.load_records``).
      free: parameter kinds (comma string or sequence; see the module doc).
      groups: element groups for per-group kinds ("auto", "element" or a mapping).
      priors: kind -> prior sigma (natural units; scalar or per component;
        ``math.inf`` for none). Defaults: ``DEFAULT_PRIOR`` (weak).
      bounds: kind -> (lower, upper) natural units (default ``DEFAULT_BOUNDS``).
      segment_length: samples per shooting segment (static).
      substeps: simulator steps per sample interval; integrator: "euler"
        (default), "semi_implicit" or "rk4" (the synthetic case of
        tests/test_fit.py: Euler 5.2 s cold / 2.1 s warm, RK4 11 s / 7 s;
        the rollouts use the element-vectorised loads kernel, which compiles
        in a third of the unrolled kernel's time: docs/gradients.md).
      adam_steps, adam_lr: first phase (optax.adam on normalised variables).
      finisher: "lm" (Levenberg-Marquardt), "lbfgs" (optax.lbfgs) or "none";
        finish_steps: its iteration limit; tol: relative cost decrease to stop.
      state_steps: Gauss-Newton steps on the segment states alone, first.
      continuity_sigma: (10,) per state component (natural units), default
        ``CONTINUITY_SIGMA``; adam_continuity_factor relaxes it during Adam.
      covariance_scale: "noise" (trust the stated noise) or "residual" (times reduced chi^2).
      table_states: flap states freed by cl_table/cd_table ("neutral", "down", "up").
      atmosphere: default ``ISA()``; state_defaults: guesses for unmeasured
        channels at segment starts (e.g. {"altitude": 500.0}).
      jacobian: "central" (default: central differences of the batched, compiled
        simulator, step ``FD_STEP`` in normalised units) or "forward"
        (``jax.jacfwd`` through the rollout: exact; on the synthetic case
        10.5 s cold / 1.5 s warm against central differences' 5.2 s / 2.1 s, so
        faster once compiled; benchmarks/fit_throughput.py checks that the two
        agree).
      progress: tqdm progress bar (default: on when the fit has > 50 iterations).
    Returns:
      a ``FitResult``.
    """
    t_start = _time.perf_counter()
    records, seg_len = _check_options(records, finisher, jacobian, covariance_scale, segment_length)
    out_dtype = jnp.result_type(float)
    with jax.enable_x64(True):
        ac64 = jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float64), aircraft)
        pb = _build_problem(ac64, records, free, groups=groups, priors=priors, bounds=bounds,
                            table_states=table_states, seg_len=seg_len, substeps=substeps, integrator=integrator,
                            jacobian=jacobian, continuity_sigma=continuity_sigma, state_defaults=state_defaults)
        atmosphere = ISA() if atmosphere is None else atmosphere

        def evaluate(x, cont_scale=1.0, freeze=False):
            return normal_equations(x, pb.data, pb.pdata, ac64, atmosphere, jnp.asarray(cont_scale, jnp.float64),
                                    jnp.asarray(freeze), cfg=pb.cfg)

        x, converged, history, phases = _optimise(
            evaluate, jnp.zeros(pb.cfg.n_params + 10 * pb.n_segments), pb, state_steps=state_steps,
            adam_steps=adam_steps, adam_lr=adam_lr, adam_continuity_factor=adam_continuity_factor,
            finisher=finisher, finish_steps=finish_steps, tol=tol, progress=progress)
        final = evaluate(x)
        out = _outcome(ac64, records, pb, x, final, covariance_scale)
    fitted_out = jax.tree_util.tree_map(lambda v: jnp.asarray(v, out_dtype), out["fitted"])
    msg = (f"{'converged' if converged else 'stopped'} after {len(history)} iterations; "
           f"continuity cost {float(final['cost_cont']):.3g}")
    return FitResult(
        aircraft=fitted_out, params=out["params"], nominal=out["nominal"], std=out["std"],
        covariance=out["covariance"], labels=out["labels"], loss_history=[float(h) for h in history],
        phase_history=phases, chi2=out["chi2"], dof=out["dof"], chi2_per_channel=out["chi2_per_channel"],
        rms_residual=out["rms_residual"], predictions=out["predictions"], records=records,
        segment_states=out["segment_states"], converged=bool(converged), seconds=_time.perf_counter() - t_start,
        message=msg)


def _check_options(records, finisher, jacobian, covariance_scale, segment_length):
    """Validated records (a list) and the segment length; ``FitError`` naming a bad option."""
    if isinstance(records, FlightRecord):
        records = [records]
    records = [validate_record(r) for r in records]
    if not records:
        raise FitError("no records to fit")
    if finisher not in ("lm", "lbfgs", "none"):
        raise FitError(f"finisher={finisher!r}: use 'lm', 'lbfgs' or 'none'")
    if jacobian not in ("central", "forward"):
        raise FitError(f"jacobian={jacobian!r}: use 'central' or 'forward'")
    if covariance_scale not in ("noise", "residual"):
        raise FitError(f"covariance_scale={covariance_scale!r}: use 'noise' or 'residual'")
    seg_len = int(segment_length)
    if seg_len < 2:
        raise FitError(f"segment_length must be >= 2 samples, got {segment_length}")
    return records, seg_len


class _Problem(NamedTuple):
    """One fit's static configuration and host/device data (float64)."""

    cfg: FitConfig
    blocks: list  # of ParameterBlock
    data_np: dict  # segments' host arrays (``fit_segments.segments``)
    where: list  # (record, first sample, valid samples) per segment
    data: dict  # data_np on the device
    pdata: dict  # parameter normalisation, priors, bases, state scales
    nominal: np.ndarray  # (P,) natural units
    scale: np.ndarray  # (P,)
    lo: jax.Array  # (P + 10 S,) normalised bounds
    hi: jax.Array

    @property
    def n_segments(self) -> int:
        return int(self.data_np["dt"].shape[0])


def _build_problem(ac64, records, free, *, groups, priors, bounds, table_states, seg_len, substeps, integrator,
                   jacobian, continuity_sigma, state_defaults) -> _Problem:
    """The parameter blocks, segments, normalisation and bounds of a fit."""
    free_kinds = parse_free(free)
    blocks = make_blocks(ac64, free_kinds, groups, dict(priors or {}), dict(bounds or {}), tuple(table_states))
    ballast = ballast_index(ac64) if {"cg", "inertia"} & set(free_kinds) else 0
    kinds, start = [], 0
    for b in blocks:
        kinds.append((b.kind, start, start + len(b.labels)))
        start += len(b.labels)
    channels = tuple(c for c in OUTPUT_CHANNELS if any(c in r.outputs for r in records))
    cfg = FitConfig(tuple(kinds), channels, seg_len, int(substeps), integrator, ballast, start, jacobian)
    data_np, where = segments(records, channels, seg_len, dict(state_defaults or {}))
    n_seg = data_np["dt"].shape[0]
    cont = np.asarray(CONTINUITY_SIGMA if continuity_sigma is None else continuity_sigma, float)
    cat = lambda f: np.concatenate([getattr(b, f) for b in blocks])  # noqa: E731
    nominal_v, scale_v, prior_v = cat("nominal"), cat("scale"), cat("prior_sigma")
    pdata = dict(nominal=jnp.asarray(nominal_v), scale=jnp.asarray(scale_v),
                 prior_w=jnp.asarray(np.where(np.isfinite(prior_v), scale_v / prior_v, 0.0)),
                 basis={b.kind: jnp.asarray(b.basis) for b in blocks if b.basis is not None},
                 state_scale=jnp.asarray(STATE_SCALE), cont_sigma=jnp.asarray(cont),
                 state_prior_w=jnp.asarray(STATE_SCALE / STATE_PRIOR_SIGMA))
    data = {k: jnp.asarray(v) for k, v in data_np.items()}
    lo = np.concatenate([(cat("lower") - nominal_v) / scale_v, np.full(10 * n_seg, -np.inf)])
    hi = np.concatenate([(cat("upper") - nominal_v) / scale_v, np.full(10 * n_seg, np.inf)])
    return _Problem(cfg, blocks, data_np, where, data, pdata, nominal_v, scale_v, jnp.asarray(lo), jnp.asarray(hi))


def _optimise(evaluate, x, pb: _Problem, *, state_steps, adam_steps, adam_lr, adam_continuity_factor, finisher,
              finish_steps, tol, progress):
    """The three phases from x: (x, converged, cost history, phase of each entry)."""
    history, phases = [], []
    bar = progress_bar(state_steps + adam_steps + finish_steps, progress)
    converged = False
    lo, hi = pb.lo, pb.hi
    try:
        # phase 1: segment states only (Gauss-Newton with damping)
        x, _ = levenberg_marquardt(evaluate, x, lo, hi, state_steps, tol, history, phases, "states", bar,
                                   freeze=True)
        # phase 2: Adam, relaxed continuity
        if adam_steps > 0:
            x = adam(evaluate, x, lo, hi, adam_steps, adam_lr, adam_continuity_factor, history, phases, bar)
        # phase 3: finisher
        if finisher == "lm":
            x, converged = levenberg_marquardt(evaluate, x, lo, hi, finish_steps, tol, history, phases, "lm", bar)
        elif finisher == "lbfgs":
            x, converged = lbfgs(evaluate, x, lo, hi, finish_steps, tol, history, phases, bar)
    finally:
        if bar is not None:
            bar.close()
    return x, converged, history, phases


def _outcome(ac64, records, pb: _Problem, x, final: dict, covariance_scale: str) -> dict:
    """The fitted aircraft, values, covariance, chi^2 and per-record predictions at the optimum x."""
    P, S, channels = pb.cfg.n_params, pb.n_segments, pb.cfg.channels
    a = np.asarray(final["a"])
    try:
        cov_full = np.linalg.inv(a)
    except np.linalg.LinAlgError:
        cov_full = np.linalg.pinv(a)
    n_meas = int(np.count_nonzero(pb.data_np["weight"]))
    dof = max(n_meas - (P + 10 * S), 1)
    chi2 = float(final["cost_meas"])
    cov = cov_full[:P, :P] * np.outer(pb.scale, pb.scale)
    if covariance_scale == "residual":
        cov = cov * (chi2 / dof)
    x_np = np.asarray(x)
    values_v = pb.nominal + pb.scale * x_np[:P]
    values = {k: jnp.asarray(values_v[a_:b_]) for k, a_, b_ in pb.cfg.kinds}
    fitted = apply_values(ac64, values, pb.pdata["basis"], pb.cfg.ballast)
    labels = tuple(lbl for b in pb.blocks for lbl in b.labels)
    predictions, rms = _predictions(records, channels, pb.where, np.asarray(final["pred"]))
    std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    return dict(fitted=fitted, labels=labels, params=dict(zip(labels, map(float, values_v))),
                nominal=dict(zip(labels, map(float, pb.nominal))), std=dict(zip(labels, map(float, std))),
                covariance=cov, chi2=chi2, dof=dof,
                chi2_per_channel={c: float(v) for c, v in zip(channels, np.asarray(final["per_channel"]))},
                rms_residual=rms, predictions=predictions,
                segment_states=np.asarray(pb.data_np["zref"] + STATE_SCALE * x_np[P:].reshape(S, 10)))


def _predictions(records, channels, where, pred):
    """Per record, channel -> (T,) simulated output from the segments' predictions (S, L, C), and the
    RMS residual per channel over all records (angles wrapped)."""
    predictions = [dict() for _ in records]
    sq = {c: 0.0 for c in channels}
    cnt = {c: 0 for c in channels}
    for s_i, (ri, k0, nvalid) in enumerate(where):
        for ci, c in enumerate(channels):
            if c not in records[ri].outputs:
                continue
            arr = predictions[ri].setdefault(c, np.full(records[ri].num_samples, np.nan))
            arr[k0:k0 + nvalid] = pred[s_i, :nvalid, ci]
    for ri, rec in enumerate(records):
        for c in rec.outputs:
            d = predictions[ri][c] - rec.outputs[c]
            if c in ANGLE_CHANNELS:
                d = np.arctan2(np.sin(d), np.cos(d))
            sq[c] += float(np.sum(d * d))
            cnt[c] += d.size
    return predictions, {c: math.sqrt(sq[c] / cnt[c]) for c in channels if cnt[c]}

__all__ = ["ALIASES", "CONTINUITY_SIGMA", "DEFAULT_BOUNDS", "DEFAULT_PRIOR", "FD_STEP", "FREE_KINDS", "STATE_NAMES",
           "STATE_PRIOR_SIGMA", "STATE_SCALE", "FitError", "FitResult", "apply_parameters", "element_groups", "fit",
           "state_from_z", "z_from_state"]
