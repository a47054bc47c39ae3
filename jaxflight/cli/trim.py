"""``jaxflight trim``: trim over a grid of flight conditions, write a table and plots, print the modes.

Example::

    jaxflight trim --airspeed 30:90:61 --altitude 0,3000 --out results/

Each grid flag takes a value (``45``), a comma list (``0,3000``) or
``start:stop:count`` (``30:90:61``, evenly spaced, ends included); lists may
mix both (``0,1000:3000:3``). The grid is the outer product of all flags.
A value starting with a minus sign needs the ``=`` form:
``--flight-path-angle=-2,0,3``. Units: airspeed m/s, altitude m, angles deg,
turn rate deg/s.

Writes to ``--out`` (created if needed):
  trim.csv            one row per grid point (status, reason, angles, controls, ...)
  trim_curves.png     throttle, elevator and angle of attack against airspeed, one
                      line per altitude, with the minimum trim speed (stall or
                      elevator limit) marked
  power_required.png  thrust power T V [kW] against airspeed
and prints a summary and the dynamic modes at one point (``--modes-at``).
"""

from __future__ import annotations

import argparse
import csv
import math
import os
from pathlib import Path

import numpy as np

from jaxflight.cli import AIRCRAFT_HELP, aircraft_from_spec

_GRID_FLAGS = {
    "airspeed": ("m/s", "true airspeed"),
    "altitude": ("m", "altitude"),
    "flight_path_angle": ("deg", "flight-path angle, + climbing"),
    "bank": ("deg", "bank angle of a coordinated turn, + right"),
    "turn_rate": ("deg/s", "turn rate of a coordinated turn, + right"),
    "flap": ("", "flap setting in [-1, 1]"),
}
MAX_POINTS = 1_000_000


def parse_grid(text: str, flag: str) -> np.ndarray:
    """'45' | '0,3000' | '30:90:61' | mixes of these -> 1-D float array (raises ValueError with the fix)."""
    hint = "use a value (45), a comma list (0,3000) or start:stop:count (30:90:61)"
    if text is None or not str(text).strip():
        raise ValueError(f"--{flag}: empty; {hint}")
    values: list[float] = []
    for item in str(text).split(","):
        item = item.strip()
        if not item:
            raise ValueError(f"--{flag}: empty entry in {text!r}; {hint}")
        parts = item.split(":")
        try:
            if len(parts) == 1:
                values.append(float(parts[0]))
            elif len(parts) == 3:
                start, stop = float(parts[0]), float(parts[1])
                try:
                    count = int(parts[2])
                except ValueError:
                    raise ValueError(f"--{flag}: count {parts[2]!r} in {item!r} must be an integer >= 1") from None
                if count < 1:
                    raise ValueError(f"--{flag}: count in {item!r} must be >= 1, got {count}")
                if count > MAX_POINTS:
                    raise ValueError(f"--{flag}: count in {item!r} is above {MAX_POINTS}")
                values.extend(np.linspace(start, stop, count).tolist())
            else:
                raise ValueError(f"--{flag}: cannot read {item!r}; {hint}")
        except ValueError as err:
            if str(err).startswith(f"--{flag}"):
                raise
            raise ValueError(f"--{flag}: cannot read {item!r} as numbers; {hint}") from None
    arr = np.asarray(values, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"--{flag}: values must be finite, got {text!r}")
    return arr


def _check_ranges(grids: dict) -> None:
    checks = {
        "airspeed": (lambda a: a > 0, "must be > 0 m/s"),
        "flight_path_angle": (lambda a: np.abs(a) < 60, "must lie within +-60 deg"),
        "bank": (lambda a: np.abs(a) < 80, "must lie within +-80 deg"),
        "turn_rate": (lambda a: np.abs(a) < 100, "must lie within +-100 deg/s"),
        "flap": (lambda a: np.abs(a) <= 1, "must lie in [-1, 1]"),
        "altitude": (lambda a: (a >= -5000) & (a <= 80000), "must lie in [-5000, 80000] m"),
    }
    for name, arr in grids.items():
        if arr is None:
            continue
        ok, text = checks[name]
        bad = arr[~ok(arr)]
        if bad.size:
            raise ValueError(f"--{name.replace('_', '-')} {text}; got {bad[:3].tolist()}")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "trim", help="trim over a grid of flight conditions; table, plots and modes",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--aircraft", default="bourg", help=AIRCRAFT_HELP + " (default bourg)")
    p.add_argument("--airspeed", required=True, help="true airspeed [m/s], e.g. 30:90:61")
    p.add_argument("--altitude", default="0", help="altitude [m], e.g. 0,3000 (default 0)")
    p.add_argument("--flight-path-angle", default="0", help="flight-path angle [deg], + climbing (default 0)")
    turn = p.add_mutually_exclusive_group()
    turn.add_argument("--bank", default=None, help="bank angle [deg] of a coordinated turn (default 0: wings level)")
    turn.add_argument("--turn-rate", default=None, help="turn rate [deg/s] of a coordinated turn")
    p.add_argument("--flap", default="0", help="flap setting in [-1, 1] (default 0)")
    p.add_argument("--method", default="broyden", choices=("broyden", "newton"), help="solver (default broyden)")
    p.add_argument("--float32", action="store_true", help="solve in float32 (default float64)")
    p.add_argument("--modes-at", default=None, metavar="V[,H]",
                   help="airspeed [m/s] (and altitude [m]) of the point whose modes are printed; default: the "
                        "converged point of least throttle at the first altitude")
    p.add_argument("--out", default=None, help="directory for trim.csv and the PNG plots")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    grids = {
        "airspeed": parse_grid(args.airspeed, "airspeed"),
        "altitude": parse_grid(args.altitude, "altitude"),
        "flight_path_angle": parse_grid(args.flight_path_angle, "flight-path-angle"),
        "bank": parse_grid(args.bank, "bank") if args.bank is not None else None,
        "turn_rate": parse_grid(args.turn_rate, "turn-rate") if args.turn_rate is not None else None,
        "flap": parse_grid(args.flap, "flap"),
    }
    _check_ranges(grids)
    modes_at = None
    if args.modes_at is not None:
        modes_at = parse_grid(args.modes_at, "modes-at")
        if modes_at.size not in (1, 2) or modes_at[0] <= 0:
            raise ValueError("--modes-at: give AIRSPEED or AIRSPEED,ALTITUDE with airspeed > 0, e.g. 55,3000")
    turn_name = "turn_rate" if grids["turn_rate"] is not None else "bank"
    turn_values = grids[turn_name] if grids[turn_name] is not None else np.zeros(1)
    axes = [grids["altitude"], grids["flight_path_angle"], turn_values, grids["flap"], grids["airspeed"]]
    total = int(np.prod([a.size for a in axes]))
    if total > MAX_POINTS:
        raise ValueError(f"the grid has {total} points, above {MAX_POINTS}; use fewer values")
    out_dir = Path(args.out) if args.out else None
    if out_dir is not None:
        if out_dir.exists() and not out_dir.is_dir():
            raise ValueError(f"--out: {str(out_dir)!r} exists and is not a directory")
        out_dir.mkdir(parents=True, exist_ok=True)

    import jax

    with jax.enable_x64(not args.float32):
        return _run(args, grids, axes, turn_name, modes_at, out_dir)


def _run(args, grids, axes, turn_name, modes_at, out_dir) -> int:
    from jaxflight.analysis import linearization as lin_mod
    from jaxflight.analysis import trimming as trim_mod
    from jaxflight.core.status import TRIM_LIMITS

    aircraft = aircraft_from_spec(args.aircraft)
    mesh = np.meshgrid(*axes, indexing="ij")
    alt, gam, turn, flap, speed = (g.ravel() for g in mesh)
    kw = dict(altitude=alt, flight_path_angle=np.radians(gam), flap=flap, method=args.method)
    if turn_name == "turn_rate":
        kw["turn_rate"] = np.radians(turn)
    else:
        kw["bank_angle"] = np.radians(turn)
    result = trim_mod.trim(aircraft, speed, **kw)
    res = {k: np.asarray(v) for k, v in (
        ("status", result.status), ("limits", result.limits), ("residual", result.residual),
        ("iterations", result.iterations), ("alpha", result.alpha), ("beta", result.beta), ("pitch", result.pitch),
        ("bank", result.bank_angle), ("turn_rate", result.turn_rate), ("throttle", result.controls.throttle),
        ("elevator", result.controls.elevator), ("aileron", result.controls.aileron),
        ("rudder", result.controls.rudder), ("thrust", result.thrust), ("load_factor", result.load_factor))}
    reasons = trim_mod.describe_status(res["status"], res["limits"])
    converged = res["status"] == trim_mod.TRIM_CONVERGED

    print(f"jaxflight trim: {aircraft.name}, {len(speed)} points, {int(converged.sum())} converged "
          f"({'float32' if args.float32 else 'float64'}, {args.method})")
    counts: dict[str, int] = {}
    for text in reasons[~converged]:
        counts[text] = counts.get(text, 0) + 1
    for text, count in sorted(counts.items(), key=lambda kv: -kv[1]):
        print(f"  {count:6d} {text}")
    if converged.any():
        print(f"  max residual of the converged points: {res['residual'][converged].max():.2e} "
              "(m/s^2, rad/s^2)")

    # the slowest trimmable speed per (altitude, gamma, turn, flap) curve
    curves = {}
    for key in sorted(set(zip(alt, gam, turn, flap))):
        sel = (alt == key[0]) & (gam == key[1]) & (turn == key[2]) & (flap == key[3])
        ok = sel & converged
        curves[key] = dict(sel=sel, v_min=float(speed[ok].min()) if ok.any() else math.nan)
    v_limit, limit_bits = _minimum_speeds(aircraft, trim_mod, curves, turn_name)
    for i, key in enumerate(curves):
        curves[key]["v_limit"] = float(v_limit[i])
        curves[key]["limit_reason"] = TRIM_LIMITS.describe(int(limit_bits[i]))
    for key, c in curves.items():
        label = _curve_label(key, turn_name)
        if math.isfinite(c["v_limit"]):
            print(f"  {label}: slowest trim {c['v_limit']:.2f} m/s ({c['limit_reason']} below)")
        elif turn_name == "turn_rate":  # no minimum-speed search at a fixed turn rate
            grid_min = f"{c['v_min']:.2f} m/s" if math.isfinite(c["v_min"]) else "none"
            print(f"  {label}: slowest converged grid point {grid_min}")
        else:
            print(f"  {label}: no trim found up to 150 m/s")

    if out_dir is not None:
        _write_csv(out_dir / "trim.csv", speed, alt, gam, turn, flap, turn_name, res, reasons)
        _plot(out_dir, speed, curves, res, converged, turn_name, float(trim_mod.alpha_limits(aircraft)[1]))
        print(f"wrote {out_dir / 'trim.csv'}, {out_dir / 'trim_curves.png'}, {out_dir / 'power_required.png'}")

    index = _modes_index(modes_at, speed, alt, res["throttle"], converged)
    if index is None:
        print("modes: no converged point to linearise about")
        return 0
    point = result.point(int(index))
    lin = lin_mod.linearize(aircraft, point)
    print(f"modes at V = {speed[index]:.2f} m/s, h = {alt[index]:.0f} m, gamma = {gam[index]:.2f} deg, "
          f"{'turn rate' if turn_name == 'turn_rate' else 'bank'} = {turn[index]:.2f} "
          f"{'deg/s' if turn_name == 'turn_rate' else 'deg'} (alpha {math.degrees(res['alpha'][index]):.3f} deg, "
          f"throttle {res['throttle'][index]:.4f}, elevator {res['elevator'][index]:+.4f}):")
    print(lin_mod.format_modes(lin_mod.modes(lin)))
    return 0


def _curve_label(key, turn_name) -> str:
    h, g, t, f = key
    text = f"h = {h:.0f} m"
    if g:
        text += f", gamma = {g:.1f} deg"
    if t:
        text += f", {'turn rate' if turn_name == 'turn_rate' else 'bank'} = {t:.1f}"
    if f:
        text += f", flap = {f:.2f}"
    return text


def _minimum_speeds(aircraft, trim_mod, curves, turn_name):
    keys = list(curves)
    h = np.array([k[0] for k in keys])
    g = np.radians(np.array([k[1] for k in keys]))
    t = np.array([k[2] for k in keys])
    f = np.array([k[3] for k in keys])
    if turn_name == "turn_rate":
        # the minimum-speed search is for bank-specified turns; a fixed turn rate has no single bank
        return np.full(len(keys), np.nan), np.zeros(len(keys), np.int64)
    return trim_mod.minimum_airspeed(aircraft, h, g, np.radians(t), f)


def _modes_index(modes_at, speed, alt, throttle, converged):
    if not converged.any():
        return None
    if modes_at is None:
        first = converged & (alt == alt[0])
        pool = np.flatnonzero(first if first.any() else converged)
        return int(pool[np.argmin(throttle[pool])])
    dist = np.abs(speed - modes_at[0]) / 10.0
    if modes_at.size == 2:
        dist = dist + np.abs(alt - modes_at[1]) / 1000.0
    dist = np.where(converged, dist, np.inf)
    return int(np.argmin(dist))


def _write_csv(path, speed, alt, gam, turn, flap, turn_name, res, reasons) -> None:
    deg = math.degrees
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["airspeed_m_s", "altitude_m", "flight_path_angle_deg", "bank_deg", "turn_rate_deg_s", "flap",
                    "status", "reason", "residual", "iterations", "alpha_deg", "beta_deg", "pitch_deg", "throttle",
                    "elevator", "aileron", "rudder", "thrust_N", "load_factor"])
        for i in range(len(speed)):
            w.writerow([f"{speed[i]:.6g}", f"{alt[i]:.6g}", f"{gam[i]:.6g}", f"{deg(res['bank'][i]):.8g}",
                        f"{deg(res['turn_rate'][i]):.8g}", f"{flap[i]:.6g}", int(res["status"][i]), reasons[i],
                        f"{res['residual'][i]:.3e}", int(res["iterations"][i]), f"{deg(res['alpha'][i]):.8g}",
                        f"{deg(res['beta'][i]):.8g}", f"{deg(res['pitch'][i]):.8g}", f"{res['throttle'][i]:.8g}",
                        f"{res['elevator'][i]:.8g}", f"{res['aileron'][i]:.8g}", f"{res['rudder'][i]:.8g}",
                        f"{res['thrust'][i]:.8g}", f"{res['load_factor'][i]:.8g}"])


def _plot(out_dir, speed, curves, res, converged, turn_name, alpha_stall=None) -> None:
    os.environ.setdefault("MPLBACKEND", "Agg")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [("throttle", "throttle [-]", 1.0), ("elevator", "elevator [-] (+ = trailing edge down)", 1.0),
              ("alpha", "angle of attack [deg]", 180.0 / math.pi)]
    fig, axs = plt.subplots(3, 1, figsize=(7.5, 9.5), sharex=True)
    fig2, ax2 = plt.subplots(figsize=(7.5, 4.5))
    for ci, (key, c) in enumerate(curves.items()):
        color = f"C{ci % 10}"
        sel = c["sel"]
        order = np.argsort(speed[sel])
        v = speed[sel][order]
        ok = converged[sel][order]
        label = _curve_label(key, turn_name)
        for ax, (name, _, scale) in zip(axs, panels):
            y = np.where(ok, res[name][sel][order] * scale, np.nan)
            ax.plot(v, y, "-", color=color, label=label)
        power = np.where(ok, res["thrust"][sel][order] * v / 1000.0, np.nan)
        ax2.plot(v, power, "-", color=color, label=label)
        v_lim = c.get("v_limit", math.nan)
        if math.isfinite(v_lim):
            for ax in list(axs) + [ax2]:
                ax.axvline(v_lim, color=color, ls="--", lw=1.0)
            axs[0].annotate(f"{c['limit_reason']} limit {v_lim:.1f} m/s", (v_lim, 1.0), color=color, fontsize=8,
                            xycoords=("data", "axes fraction"), xytext=(3, -4 - 11 * ci), textcoords="offset points",
                            va="top")
    top = np.nanmax(np.where(converged, res["throttle"], np.nan)) if converged.any() else 1.0
    axs[0].set_ylim(0.0, min(1.05, 1.25 * top + 1e-3))
    if alpha_stall is not None:
        axs[2].axhline(math.degrees(alpha_stall), color="r", lw=1.0, ls=":")
        axs[2].annotate("wing critical angle (stall)", (0.01, math.degrees(alpha_stall)), color="r", fontsize=8,
                        xycoords=("axes fraction", "data"), xytext=(0, -3), textcoords="offset points", va="top")
    axs[1].axhline(1.0, color="k", lw=0.5)
    axs[1].axhline(-1.0, color="k", lw=0.5)
    for ax, (_, ylabel, _) in zip(axs, panels):
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    axs[0].set_title("Trim against airspeed (dashed: slowest trimmable speed)")
    axs[0].legend(fontsize=8)
    axs[-1].set_xlabel("true airspeed [m/s]")
    fig.tight_layout()
    fig.savefig(out_dir / "trim_curves.png", dpi=110)
    ax2.set_xlabel("true airspeed [m/s]")
    ax2.set_ylabel("thrust power required T V [kW]")
    ax2.set_title("Power required (dashed: slowest trimmable speed)")
    ax2.grid(True, alpha=0.3)
    ax2.legend(fontsize=8)
    fig2.tight_layout()
    fig2.savefig(out_dir / "power_required.png", dpi=110)
    plt.close(fig)
    plt.close(fig2)
