"""``jaxflight fit``: identify aircraft parameters from flight records.

  jaxflight fit records.npz [more.npz|.csv ...] --free tables,mass --out fitted.toml

fits the chosen parameters of ``--aircraft`` (default the seed's plane) to the
records (``jaxflight.identification.records`` format), prints the parameter table with
1-sigma uncertainties, and writes: the fitted aircraft (``--out``, loadable by
``jaxflight.load_aircraft``), ``<out>_fit.json`` (values, sigmas, covariance,
loss history), ``<out>_loss.png`` and one ``<out>_residuals_<record>.png``
per record (measured vs fitted per channel, and the residual).

  jaxflight fit --make-records records.npz [--perturb 0.04] [--seed 0]

writes synthetic records instead: a "true" aircraft (lift of wing, elevator and fin,
wing drag, mass and CG changed by about ``--perturb``) flies the default identification
set (elevator 3-2-1-1, aileron/rudder/throttle doublets) with sensor noise; the
truth goes to ``<records>_truth.toml`` and ``<records>_truth.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

from jaxflight.cli import AIRCRAFT_HELP, aircraft_from_spec

DEMO_GROUPS = {"wing": ["port aileron", "port flap", "starboard flap", "starboard aileron"],
               "elevator": ["port elevator", "starboard elevator"], "fin": ["fin"]}


def register(subparsers) -> None:
    p = subparsers.add_parser("fit", help="fit aircraft parameters to flight records; write the fitted aircraft",
                              formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("records", nargs="*", type=Path, help="flight record files (.npz or .csv)")
    p.add_argument("--aircraft", default="bourg", help=AIRCRAFT_HELP + " (default bourg)")
    p.add_argument("--free", default="tables", help="comma list of free parameters: tables (= cl_scale,cd_scale), "
                   "cl_scale, cd_scale, cl_offset, cd_offset, cl_table, cd_table, incidence, control_gain, "
                   "thrust, mass, cg, inertia")
    p.add_argument("--groups", default="auto", help="'auto', 'element', 'demo' (wing/elevator/fin of the seed's "
                   "plane) or 'name=elem,elem;name=...' (element names or indices)")
    p.add_argument("--prior", action="append", default=[], metavar="KIND=SIGMA",
                   help="prior sigma of a kind, natural units (repeatable), e.g. cd_scale=0.2")
    p.add_argument("--out", type=Path, default=Path("out/fitted.toml"), help="fitted aircraft file")
    p.add_argument("--segment-length", type=int, default=40, help="samples per shooting segment")
    p.add_argument("--substeps", type=int, default=2, help="simulator steps per sample")
    p.add_argument("--integrator", default="euler", choices=["euler", "semi_implicit", "rk4"])
    p.add_argument("--adam-steps", type=int, default=50)
    p.add_argument("--adam-lr", type=float, default=0.01)
    p.add_argument("--finisher", default="lm", choices=["lm", "lbfgs", "none"])
    p.add_argument("--finish-steps", type=int, default=40)
    p.add_argument("--jacobian", default="central", choices=["central", "forward"])
    p.add_argument("--covariance-scale", default="noise", choices=["noise", "residual"])
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-plot", action="store_true", help="skip the PNGs")
    g = p.add_argument_group("synthetic records")
    g.add_argument("--make-records", type=Path, metavar="PATH", help="write synthetic records to PATH and exit")
    g.add_argument("--perturb", type=float, default=0.04, help="relative size of the true aircraft's changes")
    g.add_argument("--seed", type=int, default=0, help="noise seed")
    g.add_argument("--duration", type=float, default=8.0, help="seconds per manoeuvre")
    g.add_argument("--dt", type=float, default=0.05, help="sample interval [s]")
    g.add_argument("--airspeed", type=float, default=45.0, help="trim airspeed [m/s]")
    g.add_argument("--altitude", type=float, default=1000.0, help="trim altitude [m]")
    p.set_defaults(func=run)


def _groups(spec: str):
    if spec in ("auto", "element"):
        return spec
    if spec == "demo":
        return DEMO_GROUPS
    out = {}
    for part in spec.split(";"):
        if not part.strip():
            continue
        name, eq, members = part.partition("=")
        if not eq or not members.strip():
            raise ValueError(f"--groups: {part!r} must be name=element,element")
        out[name.strip()] = [int(m) if m.strip().isdigit() else m.strip() for m in members.split(",")]
    return out


def _priors(items):
    out = {}
    for item in items:
        kind, eq, val = item.partition("=")
        try:
            out[kind.strip()] = float(val)
        except ValueError:
            raise ValueError(f"--prior {item!r}: use KIND=SIGMA, e.g. cd_scale=0.2") from None
        if not eq:
            raise ValueError(f"--prior {item!r}: use KIND=SIGMA")
    return out


def demo_truth(aircraft, perturb: float = 0.04) -> dict:
    """The synthetic case's true parameter changes (labels for ``DEMO_GROUPS``)."""
    return {"cl_scale[wing]": 1 + perturb, "cl_scale[elevator]": 1 - 1.25 * perturb, "cl_scale[fin]": 1 + 1.25 * perturb,
            "cd_scale[wing]": 1 + 3.75 * perturb, "mass": (1 + 0.75 * perturb) * float(aircraft.mass),
            "cg_x": float(aircraft.cg[0]) + 1.25 * perturb, "cg_z": float(aircraft.cg[2]) + 0.5 * perturb}


def make_records(args) -> int:
    import jax

    from jaxflight.identification.manoeuvres import synthetic_records
    from jaxflight.identification.records import save_records
    from jaxflight.io.aircraft_writer import write_aircraft

    with jax.enable_x64(True):
        ac = aircraft_from_spec(args.aircraft)
        truth = demo_truth(ac, args.perturb)
        records, true_ac = synthetic_records(ac, truth, groups=DEMO_GROUPS, airspeed=args.airspeed,
                                             altitude=args.altitude, duration=args.duration, dt=args.dt,
                                             seed=args.seed, substeps=args.substeps, integrator=args.integrator)
        path = Path(args.make_records)
        path.parent.mkdir(parents=True, exist_ok=True)
        save_records(path, records)
        stem = path.with_suffix("")
        write_aircraft(true_ac, f"{stem}_truth.toml", name=f"{ac.name} (synthetic truth)")
        Path(f"{stem}_truth.json").write_text(json.dumps({"groups": DEMO_GROUPS, "truth": truth}, indent=2))
    print(f"wrote {len(records)} records ({', '.join(r.name for r in records)}) to {path}")
    print(f"true aircraft: {stem}_truth.toml; true values: {stem}_truth.json")
    print(f"fit them:  jaxflight fit {path} --free cl_scale,cd_scale,mass,cg --groups demo --prior cd_scale=0.2")
    return 0


def run(args) -> int:
    if args.make_records:
        return make_records(args)
    if not args.records:
        raise ValueError("give one or more record files (or --make-records PATH to create synthetic ones)")
    import jax
    import numpy as np

    from jaxflight.identification.fitting import fit
    from jaxflight.identification.records import load_records
    from jaxflight.io.aircraft_writer import write_aircraft

    records = [r for path in args.records for r in load_records(path)]
    print(f"{len(records)} records, {sum(r.num_samples for r in records)} samples; free: {args.free}")
    t0 = time.perf_counter()
    with jax.enable_x64(True):
        ac = aircraft_from_spec(args.aircraft)
        res = fit(ac, records, free=args.free, groups=_groups(args.groups), priors=_priors(args.prior),
                  segment_length=args.segment_length, substeps=args.substeps, integrator=args.integrator,
                  adam_steps=args.adam_steps, adam_lr=args.adam_lr, finisher=args.finisher,
                  finish_steps=args.finish_steps, jacobian=args.jacobian, covariance_scale=args.covariance_scale,
                  progress=not args.no_progress)
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        write_aircraft(res.aircraft, out, name=f"{ac.name} (fitted)",
                       description=f"jaxflight fit of {', '.join(str(p) for p in args.records)}, free: {args.free}")
    print(res.summary())
    print(f"fit time {time.perf_counter() - t0:.1f} s (compilation included)")
    print("RMS residuals: " + ", ".join(f"{c} {v:.3g}" for c, v in res.rms_residual.items()))
    stem = out.with_suffix("")
    summary = {"labels": list(res.labels), "params": res.params, "nominal": res.nominal, "std": res.std,
               "covariance": np.asarray(res.covariance).tolist(), "loss_history": res.loss_history,
               "phase_history": res.phase_history, "chi2": res.chi2, "dof": res.dof,
               "rms_residual": res.rms_residual, "converged": res.converged, "seconds": res.seconds}
    Path(f"{stem}_fit.json").write_text(json.dumps(summary, indent=2))
    written = [str(out), f"{stem}_fit.json"]
    if not args.no_plot:
        written += plot_fit(res, stem)
    print("wrote " + ", ".join(written))
    return 0


def plot_fit(res, stem) -> list[str]:
    """Loss history and per-record residual plots; returns the PNG paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from jaxflight.identification.records import ANGLE_CHANNELS, OUTPUT_UNITS

    paths = []
    fig, ax = plt.subplots(figsize=(6, 4))
    hist = np.asarray(res.loss_history)
    phases = np.asarray(res.phase_history)
    for ph in dict.fromkeys(res.phase_history):
        idx = np.nonzero(phases == ph)[0]
        ax.semilogy(idx, hist[idx], ".-", label=ph)
    ax.set_xlabel("iteration")
    ax.set_ylabel("cost (weighted squared residuals)")
    ax.set_title(f"fit loss; final chi2/dof = {res.chi2 / max(res.dof, 1):.3f}")
    ax.legend()
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    p = f"{stem}_loss.png"
    fig.savefig(p, dpi=100)
    plt.close(fig)
    paths.append(p)
    for rec, pred in zip(res.records, res.predictions):
        chans = list(rec.outputs)
        fig, axes = plt.subplots(len(chans), 2, figsize=(10, 1.6 * len(chans) + 0.6), sharex=True, squeeze=False)
        for i, c in enumerate(chans):
            meas, fit_ = rec.outputs[c], pred[c]
            d = fit_ - meas
            if c in ANGLE_CHANNELS:
                d = np.arctan2(np.sin(d), np.cos(d))
            axes[i, 0].plot(rec.time, meas, ".", ms=2, color="0.5", label="measured")
            axes[i, 0].plot(rec.time, fit_, "-", lw=1, color="C0", label="fit")
            axes[i, 0].set_ylabel(f"{c} [{OUTPUT_UNITS[c]}]", fontsize=8)
            axes[i, 1].plot(rec.time, d, ".", ms=2, color="C3")
            axes[i, 1].axhline(0, color="k", lw=0.5)
            sig = rec.noise[c]
            axes[i, 1].axhspan(-2 * sig, 2 * sig, color="C2", alpha=0.15)
            axes[i, 1].set_ylabel(f"residual\n(rms {math.sqrt(np.mean(d * d)):.2g})", fontsize=8)
        axes[0, 0].legend(fontsize=7)
        axes[0, 1].set_title("fit - measured (band: 2 sigma noise)", fontsize=9)
        axes[0, 0].set_title(rec.name, fontsize=9)
        axes[-1, 0].set_xlabel("time [s]")
        axes[-1, 1].set_xlabel("time [s]")
        fig.tight_layout()
        safe = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in rec.name)
        p = f"{stem}_residuals_{safe}.png"
        fig.savefig(p, dpi=90)
        plt.close(fig)
        paths.append(p)
    return paths
