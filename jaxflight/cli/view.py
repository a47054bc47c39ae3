"""``jaxflight view RESULTS``: replay a ``jaxflight simulate`` or ``jaxflight montecarlo`` output folder.

    jaxflight view RESULTS [--aircraft A] [--port P]

Serves the replay page on http://127.0.0.1:P/ (printed): every recorded lane (a montecarlo
folder's sampled lanes) in 3D, coloured by outcome (nominal, stall, ground contact, load factor),
with a time slider, play / pause / speed, lane selection and the selected lane's HUD.
Needs the viewer extra (pip install -e ".[viewer]"). See docs/viewer.md.
"""

from __future__ import annotations

import argparse


def register(subparsers) -> None:
    p = subparsers.add_parser("view", help="replay a simulate / montecarlo output folder in the browser",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("results", help="a jaxflight simulate or montecarlo output folder (or its .npz file)")
    p.add_argument("--aircraft", default=None,
                   help="the aircraft to draw: 'bourg', 'bourg-seed' or a TOML file (default: the run's, else bourg)")
    p.add_argument("--port", type=int, default=8765, help="port on 127.0.0.1 (0: any free port) (default 8765)")
    p.set_defaults(func=run)


def _aircraft(args, rec):
    """The aircraft to draw: --aircraft, else the one the montecarlo scenario names, else the seed's."""
    from pathlib import Path

    import jaxflight as jf
    from jaxflight.cli import aircraft_from_spec

    if args.aircraft is not None:
        return aircraft_from_spec(args.aircraft)
    spec = rec.aircraft
    if spec in (None, "bourg"):
        return jf.bourg()
    if spec == "bourg_seed":
        return jf.bourg("seed")
    path = Path(spec) if Path(spec).is_absolute() or rec.folder is None else rec.folder / spec
    try:
        return jf.load_aircraft(path)
    except (ValueError, OSError) as err:
        print(f"jaxflight view: cannot load the run's aircraft {spec!r} ({err}); drawing the seed's "
              "(name one with --aircraft)")
        return jf.bourg()


def run(args) -> int:
    try:
        from jaxflight.viewer import server
    except ModuleNotFoundError as err:
        raise ValueError(f"jaxflight view needs the viewer extra ({err.name} is missing): "
                         "pip install -e \".[viewer]\"") from None
    from jaxflight.export.recording import load_recording
    from jaxflight.viewer.geometry import aircraft_geometry
    from jaxflight.viewer.replay import replay_data

    rec = load_recording(args.results)  # ResultsError (a ValueError) for anything that is not results
    server.check_port(args.port)
    geometry = aircraft_geometry(_aircraft(args, rec))
    title = f"{rec.kind}: {rec.folder.name if rec.folder is not None else rec.path.name}"
    data = replay_data(rec, geometry, title=title)
    counts = ", ".join(f"{n} {o}" for o, n in data["outcomes"].items() if n)
    print(f"jaxflight view: {rec.path} ({rec.kind}): {rec.lanes} lane(s), {rec.time.size} records over "
          f"{rec.time[-1] - rec.time[0]:.1f} s; {counts}", flush=True)
    app = server.create_app(geometry=geometry, replay=data, title=title)
    return server.serve(app, args.port, label="jaxflight view")
