"""Exports of simulated flights to the tools people use to look at flights.

- ``acmi``: Tacview ACMI 2.2 text files (``write_acmi``, ``write_recording``, ``AcmiWriter``).
- ``flightgear``: FlightGear native-FDM packets (``FGNetFDM`` version 24) over UDP
  (``pack``, ``unpack``, ``fdm_values``, ``FlightGearSender``, ``stream_recording``).
- ``geo``: the flat world placed on the globe (``GeoReference``).
- ``recording``: ``jaxflight simulate`` / ``montecarlo`` output folders read back (``load_recording``).

Pure Python and NumPy (the readers use ``jaxflight`` for attitude conversions); no web stack.
"""

from . import acmi, flightgear, geo, kinematics, recording
from .acmi import AcmiWriter, write_acmi, write_recording
from .flightgear import FlightGearSender, stream_recording
from .geo import GeoReference
from .recording import Recording, ResultsError, load_recording

__all__ = ["AcmiWriter", "FlightGearSender", "GeoReference", "Recording", "ResultsError", "acmi", "flightgear",
           "geo", "kinematics", "load_recording", "recording", "stream_recording", "write_acmi", "write_recording"]
