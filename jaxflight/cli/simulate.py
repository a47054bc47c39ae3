"""``jaxflight simulate``: fly one aircraft or a batch from initial conditions given as flags.

Prints a summary, writes the trajectory (npz and CSV) and a PNG plot of
altitude, airspeed, attitude and angle of attack against time.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

from jaxflight.cli import AIRCRAFT_HELP, aircraft_from_spec


def register(subparsers) -> None:
    p = subparsers.add_parser("simulate", help="simulate one aircraft or a batch; write npz, CSV and a plot",
                              formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--aircraft", default="bourg", help=AIRCRAFT_HELP + " (default bourg)")
    p.add_argument("--n", type=int, default=1, help="number of aircraft (lanes)")
    p.add_argument("--altitude", type=float, default=1000.0, help="initial altitude [m]")
    p.add_argument("--airspeed", type=float, default=55.0, help="initial airspeed [m/s]")
    p.add_argument("--roll", type=float, default=0.0, help="initial roll [deg], + right wing down")
    p.add_argument("--pitch", type=float, default=0.0, help="initial pitch [deg], + nose up")
    p.add_argument("--heading", type=float, default=0.0, help="initial heading [deg], + nose right")
    p.add_argument("--flight-path-angle", type=float, default=0.0, help="initial flight-path angle [deg]")
    p.add_argument("--trim", action="store_true",
                   help="start from the aircraft's trim (jaxflight.trim) at --airspeed, --altitude, --flight-path-angle"
                        " (and --roll as the bank of a steady turn): sets pitch and every control")
    p.add_argument("--throttle", type=float, default=0.35, help="[0, 1]")
    p.add_argument("--elevator", type=float, default=0.0, help="[-1, 1], + trailing edge down (nose down)")
    p.add_argument("--aileron", type=float, default=0.0, help="[-1, 1], + roll right")
    p.add_argument("--rudder", type=float, default=0.0, help="[-1, 1], + yaw right")
    p.add_argument("--flap", type=float, default=0.0, help="[-1, 1], + trailing edge down")
    p.add_argument("--spread-altitude", type=float, default=0.0, help="batch: std of initial altitude [m]")
    p.add_argument("--spread-airspeed", type=float, default=0.0, help="batch: std of initial airspeed [m/s]")
    p.add_argument("--seed", type=int, default=0, help="random seed for the batch spread")
    p.add_argument("--duration", type=float, default=30.0, help="simulated time [s]")
    p.add_argument("--dt", type=float, default=0.01, help="time step [s]")
    p.add_argument("--integrator", default="rk4", choices=["euler", "semi_implicit", "rk4"])
    p.add_argument("--record-every", type=int, default=10, help="record every k-th step")
    p.add_argument("--density", type=float, default=None, help="constant air density [kg/m^3] instead of ISA")
    p.add_argument("--wind", type=str, default="0,0,0", help="steady world-frame wind x,y,z [m/s]")
    p.add_argument("--x64", action="store_true", help="float64")
    p.add_argument("--out", type=Path, default=Path("out/simulate"), help="output directory")
    p.add_argument("--no-plot", action="store_true", help="skip the PNG")
    from jaxflight.export.options import add_arguments

    add_arguments(p)  # --acmi FILE, --fgfs HOST:PORT, --geo-ref (jaxflight.export)
    p.set_defaults(func=run)


def _validate(args) -> list[float]:
    if args.n < 1:
        raise ValueError(f"--n must be >= 1, got {args.n}")
    if not (args.dt > 0 and math.isfinite(args.dt)):
        raise ValueError(f"--dt must be a finite time step > 0 [s], got {args.dt}")
    if not (args.duration > 0 and math.isfinite(args.duration)):
        raise ValueError(f"--duration must be > 0 [s], got {args.duration}")
    if args.record_every < 1:
        raise ValueError(f"--record-every must be >= 1, got {args.record_every}")
    for name in ("altitude", "airspeed", "roll", "pitch", "heading", "flight_path_angle", "throttle", "elevator",
                 "aileron", "rudder", "flap", "spread_altitude", "spread_airspeed"):
        if not math.isfinite(getattr(args, name)):
            raise ValueError(f"--{name.replace('_', '-')} must be finite, got {getattr(args, name)}")
    if args.density is not None and not (args.density >= 0 and math.isfinite(args.density)):
        raise ValueError(f"--density must be >= 0 [kg/m^3], got {args.density}")
    try:
        wind = [float(v) for v in args.wind.split(",")]
    except ValueError:
        raise ValueError(f"--wind must be three numbers x,y,z [m/s], got {args.wind!r}") from None
    if len(wind) != 3 or not all(math.isfinite(v) for v in wind):
        raise ValueError(f"--wind must be three finite numbers x,y,z [m/s], got {args.wind!r}")
    return wind


def run(args) -> int:
    wind = _validate(args)
    from jaxflight.export import options

    options.check(args)
    import jax

    if args.x64:
        jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np

    import jaxflight as jf
    from jaxflight.io.trajectory import trajectory_table, write_csv

    aircraft = aircraft_from_spec(args.aircraft)
    steps = int(round(args.duration / args.dt))
    steps -= steps % args.record_every
    if steps < args.record_every:
        raise ValueError("--duration must cover at least one recorded interval (record_every * dt)")
    key_alt, key_speed = jax.random.split(jax.random.PRNGKey(args.seed))
    altitude = args.altitude + args.spread_altitude * jax.random.normal(key_alt, (args.n,))
    airspeed = args.airspeed + args.spread_airspeed * jax.random.normal(key_speed, (args.n,))
    atmosphere = jf.ISA() if args.density is None else jf.ConstantAtmosphere(args.density)
    pitch, controls = math.radians(args.pitch), jf.Controls(throttle=args.throttle, aileron=args.aileron,
                                                            elevator=args.elevator, rudder=args.rudder, flap=args.flap)
    if args.trim:  # solved in float64 (as `jaxflight trim` does by default), flown in the run's dtype
        with jax.enable_x64(True):
            ac64 = jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float64), aircraft)
            point = jf.trim(ac64, args.airspeed, args.altitude, math.radians(args.flight_path_angle),
                            bank_angle=math.radians(args.roll), flap=args.flap, atmosphere=atmosphere)
            point = jax.tree_util.tree_map(np.asarray, point)
        dtype = jnp.result_type(float)
        point = jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype) if np.issubdtype(a.dtype, np.floating)
                                       else jnp.asarray(a), point)
        if not bool(point.converged):
            raise ValueError(f"--trim: no trim of {aircraft.name} at {args.airspeed} m/s, {args.altitude} m: "
                             f"{point.describe()}")
        pitch, controls = float(point.pitch), point.controls
        print(f"jaxflight simulate: trim at {args.airspeed:g} m/s, {args.altitude:g} m: pitch "
              f"{math.degrees(pitch):.2f} deg, throttle {float(controls.throttle):.3f}, elevator "
              f"{float(controls.elevator):.3f}, aileron {float(controls.aileron):.3f}, rudder {float(controls.rudder):.3f}")
    state = jf.initial_state(altitude=altitude, airspeed=airspeed, roll=math.radians(args.roll),
                             pitch=pitch, heading=math.radians(args.heading),
                             flight_path_angle=math.radians(args.flight_path_angle))
    if args.trim:  # the trimmed state itself (sideslip and turn rates included), heading 0, with the spreads
        lane = lambda x: jnp.broadcast_to(x, (args.n,) + jnp.shape(x))  # noqa: E731
        trimmed = jax.tree_util.tree_map(lane, point.state)
        velocity = trimmed.velocity * (airspeed / args.airspeed)[:, None] if args.airspeed > 0 else trimmed.velocity
        state = trimmed.replace(position=trimmed.position.at[:, 2].set(altitude), velocity=velocity)
    wind_vec = jnp.asarray(wind)

    simulate = jax.jit(jax.vmap(lambda s: jf.rollout(aircraft, s, controls, args.dt, steps, integrator=args.integrator,
                                                     record_every=args.record_every, atmosphere=atmosphere,
                                                     wind=wind_vec)))
    t0 = time.perf_counter()
    compiled = simulate.lower(state).compile()
    t1 = time.perf_counter()
    final, traj = jax.block_until_ready(compiled(state))
    t2 = time.perf_counter()

    initial = jax.tree_util.tree_map(lambda x: x[:, None], state)
    traj = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b], axis=1), initial, traj)
    times = np.arange(traj.position.shape[1]) * args.record_every * args.dt
    table = trajectory_table(aircraft, traj, controls, times, atmosphere=atmosphere, wind=wind_vec)

    args.out.mkdir(parents=True, exist_ok=True)
    np.savez(args.out / "trajectory.npz", **table)
    csv_lanes = min(args.n, 64)
    write_csv(args.out / "trajectory.csv", table, lanes=csv_lanes)
    if not args.no_plot:
        from jaxflight.io.plots import plot_trajectory

        plot_trajectory(table, args.out / "trajectory.png", title=f"{aircraft.name}: {args.n} aircraft")

    status = np.asarray(final.status)
    alt, spd = table["altitude"][:, -1], table["airspeed"][:, -1]
    rate = args.n * steps / (t2 - t1)
    print(f"jaxflight simulate: {aircraft.name}, {args.n} aircraft, {steps} steps of {args.dt} s "
          f"({args.integrator}), {args.duration:.1f} s simulated")
    print(f"  compile {t1 - t0:.2f} s, run {t2 - t1:.3f} s ({rate / 1e6:.2f} M aircraft-steps/s)")
    print(f"  {'':18s}{'initial':>12s}{'final mean':>12s}{'final min':>12s}{'final max':>12s}")
    for name, unit in (("altitude", "m"), ("airspeed", "m/s"), ("pitch_deg", "deg"), ("roll_deg", "deg"),
                       ("alpha_deg", "deg")):
        col = table[name]
        print(f"  {name + ' [' + unit + ']':18s}{col[0, 0]:12.2f}{col[:, -1].mean():12.2f}"
              f"{col[:, -1].min():12.2f}{col[:, -1].max():12.2f}")
    print(f"  stalled at the end: {int(table['stall'][:, -1].sum())}/{args.n}; "
          f"ground reached: {int((table['altitude'].min(axis=1) <= 0).sum())}/{args.n}; "
          f"flagged lanes: {int(np.count_nonzero(status))}/{args.n}")
    print(f"  final altitude spread {alt.std():.2f} m, airspeed spread {spd.std():.2f} m/s")
    written = ["trajectory.npz", f"trajectory.csv (first {csv_lanes} lanes)"]
    if not args.no_plot:
        written.append("trajectory.png")
    print(f"  wrote {', '.join(written)} to {args.out}/")
    for line in options.export_results(args, args.out, "simulate"):
        print(f"  {line}")
    return 0
