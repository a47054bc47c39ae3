"""Command-line options for the exports, shared by ``simulate``, ``montecarlo``, ``fly`` and ``view``.

``add_arguments(parser, acmi=True, fgfs=True)`` adds ``--acmi FILE``, ``--fgfs HOST:PORT`` and
``--geo-ref LAT,LON[,ALT]``; ``export_results(args, folder, command)`` writes / sends what they ask
for from a finished run's output folder.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from .geo import GeoReference


def add_arguments(parser, *, acmi: bool = True, fgfs: bool = True) -> None:
    """Add the export flags to an ``argparse`` parser."""
    if acmi:
        parser.add_argument("--acmi", type=Path, default=argparse.SUPPRESS, metavar="FILE",
                            help="also write a Tacview ACMI 2.2 text file of the flight(s)")
    if fgfs:
        parser.add_argument("--fgfs", default=argparse.SUPPRESS, metavar="HOST:PORT",
                            help="send FlightGear native-FDM packets (UDP) there; start FlightGear with "
                                 "--fdm=external --native-fdm=socket,in,60,,PORT,udp")
    g = GeoReference()
    parser.add_argument("--geo-ref", default=argparse.SUPPRESS, metavar="LAT,LON[,ALT]",
                        help="where the flat world's origin lies on the globe for the exports [deg, deg, m above "
                             f"sea level] (default {g.latitude},{g.longitude},{g.altitude:g}: San Francisco Intl)")


def reference(args) -> GeoReference:
    """The ``GeoReference`` the flags name (checked: a clear error for a bad value)."""
    text = getattr(args, "geo_ref", None)
    return GeoReference() if text is None else GeoReference.parse(text)


def check(args) -> None:
    """Validate the export flags before a long run starts (raises ``ValueError``)."""
    from .flightgear import parse_address

    reference(args)
    if getattr(args, "fgfs", None) is not None:
        parse_address(args.fgfs)
    acmi = getattr(args, "acmi", None)
    if acmi is not None and not Path(acmi).parent.exists():
        raise ValueError(f"--acmi: the folder of {str(acmi)!r} does not exist")


def export_results(args, folder, command: str) -> list[str]:
    """After a run that wrote ``folder``: the ACMI file and the FlightGear stream the flags ask for.

    Returns lines to print. The FlightGear stream plays lane 0 in real time (blocking).
    """
    from .acmi import write_recording
    from .recording import load_recording

    lines = []
    acmi, fgfs = getattr(args, "acmi", None), getattr(args, "fgfs", None)
    if acmi is None and fgfs is None:
        return lines
    rec = load_recording(folder)
    ref = reference(args)
    if acmi is not None:
        write_recording(acmi, rec, reference=ref)
        lines.append(f"wrote {acmi} (Tacview ACMI 2.2, {rec.lanes} aircraft, {rec.time.size} frames)")
    if fgfs is not None:
        from .flightgear import stream_recording

        print(f"jaxflight {command}: sending lane {int(rec.lane[0])} to FlightGear at {fgfs} in real time "
              f"({rec.time[-1] - rec.time[0]:.1f} s; Ctrl-C stops)", flush=True)
        try:
            sent = stream_recording(rec, fgfs, reference=ref)
        except KeyboardInterrupt:
            sent = None
        lines.append(f"sent {'the' if sent is None else sent} FGNetFDM packets to {fgfs}"
                     + (" (interrupted)" if sent is None else ""))
    return lines
