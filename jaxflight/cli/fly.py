"""``jaxflight fly``: the seed's real-time flight, in the browser.

    jaxflight fly [--aircraft A] [--port P] [--integrator rk4|semi_implicit] [--acmi FILE] [--fgfs HOST:PORT]
    jaxflight fly --exit-when-ready      # trim and compile only (fills the compilation cache), then exit

Serves a page on http://127.0.0.1:P/ (printed; nothing is opened or reached on the network
except FlightGear's HOST:PORT when asked): the aircraft flown live from the keyboard (arrows:
stick, X / C: rudder, PgUp / PgDn: throttle, ] / [: flaps, R: reset to trim, P: pause, V: view).
Needs the viewer extra (pip install -e ".[viewer]"). See docs/viewer.md.
"""

from __future__ import annotations

import argparse
import time

from jaxflight.cli import aircraft_from_spec


def register(subparsers) -> None:
    p = subparsers.add_parser("fly", help="fly one aircraft in real time in the browser (local web page)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--aircraft", default="bourg", help="'bourg', 'bourg-seed' or a path to an aircraft TOML file")
    p.add_argument("--port", type=int, default=8765, help="port on 127.0.0.1 (0: any free port) (default 8765)")
    p.add_argument("--airspeed", type=float, default=55.0, help="trim airspeed [m/s] (start and reset) (default 55)")
    p.add_argument("--altitude", type=float, default=1000.0, help="trim altitude [m] (default 1000)")
    p.add_argument("--integrator", default="rk4", choices=["rk4", "semi_implicit"],
                   help="time stepping (default rk4)")
    p.add_argument("--dt", type=float, default=0.01, help="time step [s] (default 0.01)")
    p.add_argument("--exit-when-ready", action="store_true",
                   help="trim and compile, print the time to ready, then exit without serving (e.g. to fill the "
                        "compilation cache, or to time a start)")
    from jaxflight.export.options import add_arguments

    add_arguments(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from jaxflight.export import options

    options.check(args)
    try:
        from jaxflight.viewer import server
    except ModuleNotFoundError as err:
        raise ValueError(f"jaxflight fly needs the viewer extra ({err.name} is missing): "
                         "pip install -e \".[viewer]\"") from None
    from jaxflight.viewer.flight import FlightSimulator
    from jaxflight.viewer.geometry import aircraft_geometry

    server.check_port(args.port)  # fail fast, before compiling
    aircraft = aircraft_from_spec(args.aircraft)
    print(f"jaxflight fly: {aircraft.name}, trimming at {args.airspeed:g} m/s and {args.altitude:g} m and "
          f"compiling the step ({args.integrator}, dt = {args.dt:g} s) ...", flush=True)
    t0 = time.perf_counter()
    sim = FlightSimulator(aircraft, airspeed=args.airspeed, altitude=args.altitude, dt=args.dt,
                          integrator=args.integrator)
    trim = sim.trim_controls
    print(f"  ready in {time.perf_counter() - t0:.1f} s; trim: throttle {trim['throttle']:.3f}, "
          f"elevator {trim['elevator']:+.3f}, body angle of attack {sim.trim_alpha_deg:.2f} deg", flush=True)
    if args.exit_when_ready:
        return 0
    ref = options.reference(args)
    acmi_path, fg_address = getattr(args, "acmi", None), getattr(args, "fgfs", None)
    acmi = fgfs = None
    if acmi_path is not None:
        from jaxflight.export.acmi import AcmiWriter

        acmi = AcmiWriter(acmi_path, reference=ref, title=f"jaxflight fly: {aircraft.name}",
                          recorder="jaxflight fly")
        print(f"  recording the flight to {acmi_path} (Tacview ACMI 2.2)")
    if fg_address is not None:
        from jaxflight.export.flightgear import FlightGearSender

        fgfs = FlightGearSender(fg_address, ref)
        print(f"  sending FGNetFDM packets to {fg_address} (UDP)")
    app = server.create_app(geometry=aircraft_geometry(aircraft), simulator=sim, acmi=acmi, fgfs=fgfs,
                            title=f"jaxflight fly: {aircraft.name}")
    try:
        return server.serve(app, args.port, label="jaxflight fly")
    finally:
        if acmi is not None:
            acmi.close()
            print(f"jaxflight fly: wrote {acmi_path}")
