"""Flat-earth world positions to geodetic longitude / latitude / altitude, and back.

jaxflight's world is flat (docs/design.md, Conventions): x North, y West, z Up [m], heading 0 along +x. Viewers
that live on a globe (Tacview, FlightGear) need geodetic coordinates, so the world origin is
pinned to a reference point and the horizontal plane is laid onto the WGS-84 ellipsoid around it
with a local equirectangular mapping::

    latitude  = lat0 + x / M(lat0)                 [rad]
    longitude = lon0 - y / (N(lat0) cos lat0)      [rad]   (east = -y)
    altitude  = alt0 + z                           [m above the ellipsoid, taken as sea level]

with M and N the WGS-84 meridian and prime-vertical radii of curvature at the reference latitude.
The mapping is exact to invert (``GeoReference.to_world``), keeps the flat world's ground at one
altitude (what a flat-earth simulation means), and distorts distances by less than
``|x| tan(lat0) / R`` relatively (0.1 % at 10 km from the reference at 37 deg). True heading is
the flat-earth heading (north stays north), so attitudes carry over unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: WGS-84 semi-major axis [m] and flattening.
WGS84_A = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)


@dataclass(frozen=True)
class GeoReference:
    """Where the flat world's origin (x = y = z = 0) lies on the Earth.

    Attributes:
      latitude: geodetic latitude of the origin [deg], |lat| < 89.
      longitude: longitude of the origin [deg], east positive.
      altitude: altitude of the flat world's ground (z = 0) above sea level [m].

    The default is San Francisco International's reference point (FlightGear's default
    airport, elevation 4 m), so FlightGear shows its scenery there out of the box.
    """

    latitude: float = 37.6189
    longitude: float = -122.3750
    altitude: float = 4.0

    def __post_init__(self):
        for name in ("latitude", "longitude", "altitude"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
                raise ValueError(f"GeoReference.{name} must be a finite number, got {value!r}")
        if abs(self.latitude) >= 89.0:
            raise ValueError(f"GeoReference.latitude must be within (-89, 89) deg, got {self.latitude}")
        if not -180.0 <= self.longitude <= 180.0:
            raise ValueError(f"GeoReference.longitude must be within [-180, 180] deg, got {self.longitude}")

    @classmethod
    def parse(cls, text: str, flag: str = "--geo-ref") -> GeoReference:
        """``"LAT,LON"`` or ``"LAT,LON,ALT"`` (degrees, degrees, metres), as given on a command line."""
        parts = [p.strip() for p in str(text).split(",")]
        try:
            values = [float(p) for p in parts]
        except ValueError:
            values = []
        if len(values) not in (2, 3):
            raise ValueError(f"{flag} must be LAT,LON or LAT,LON,ALT (deg, deg, m), got {text!r}")
        try:
            return cls(*values)
        except ValueError as err:
            raise ValueError(f"{flag}: {err}") from None

    @property
    def radii(self) -> tuple[float, float]:
        """(M, N): meridian and prime-vertical radii of curvature at the reference latitude [m]."""
        s = math.sin(math.radians(self.latitude))
        w = 1.0 - WGS84_E2 * s * s
        return WGS84_A * (1.0 - WGS84_E2) / w ** 1.5, WGS84_A / math.sqrt(w)

    def to_geodetic(self, position) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World positions (..., 3) [m] -> (longitude [deg], latitude [deg], altitude [m]), each (...)."""
        p = np.asarray(position, dtype=np.float64)
        if p.shape[-1:] != (3,):
            raise ValueError(f"positions must have a last axis of 3 (x, y, z), got shape {p.shape}")
        m, n = self.radii
        lat = self.latitude + np.degrees(p[..., 0] / m)
        lon = self.longitude - np.degrees(p[..., 1] / (n * math.cos(math.radians(self.latitude))))
        return lon, lat, self.altitude + p[..., 2]

    def to_world(self, longitude, latitude, altitude) -> np.ndarray:
        """The inverse of ``to_geodetic``: (longitude [deg], latitude [deg], altitude [m]) -> (..., 3) [m]."""
        m, n = self.radii
        lon, lat, alt = (np.asarray(v, dtype=np.float64) for v in (longitude, latitude, altitude))
        x = np.radians(lat - self.latitude) * m
        y = -np.radians(lon - self.longitude) * n * math.cos(math.radians(self.latitude))
        return np.stack(np.broadcast_arrays(x, y, alt - self.altitude), axis=-1)
