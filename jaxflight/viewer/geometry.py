"""What the page draws of an aircraft: one panel per element, from the aircraft's own data.

The flight model knows each element's position, incidence, dihedral and area, not its outline, so
the drawing makes a choice (documented in docs/viewer.md):

- a lifting element (a table with non-zero C_L) is a flat rectangle through its centre of mass,
  in the plane normal to its normal vector, chord along its chord direction, of its area with
  span / chord = ``PANEL_ASPECT`` (2); its trailing ``HINGE_FRACTION`` (30 %) is the moving
  surface when the element has a deflection mix (aileron, elevator, flap), and the whole panel
  turns with its incidence mix (the seed's rotating fin);
- a drag-only element (``drag_coefficient``) is a cube of its frontal area;
- an element with no aerodynamic force (the seed's fuselage, mass only) is a body along x from
  itself to the rearmost element and as far forward, its planform area over that length wide.

So a user's aircraft file shows its own shape. Positions are relative to the centre of gravity,
body frame (x forward, y port, z up) [m].
"""

from __future__ import annotations

import math

import numpy as np

PANEL_ASPECT = 2.0
HINGE_FRACTION = 0.3
#: Largest surface deflection drawn [deg] at a deflection of 1 (visual only; the tables set the aerodynamics).
DRAWN_DEFLECTION_DEG = 20.0


def aircraft_geometry(aircraft) -> dict:
    """The JSON-ready drawing of an aircraft (see the module doc).

    Returns:
      {"name", "mass" [kg], "span" [m] (overall, drawn), "length" [m], "elements": [ {"name",
      "kind" ("panel": lifting; "box": drag-only appendage; "body": the
      heaviest non-lifting element, e.g. the fuselage, mass-only or drag-only), "r" (3,) [m], "incidence" [rad], "dihedral" [rad],
      "span", "chord" [m] (panel), "size" (3,) [m] (box / body: length x, width y, height z),
      "deflection_mix" (4,), "incidence_mix" (4,) [rad] per control in ``CONTROL_AXES``,
      "stall_warning" (bool)} ], "control_axes", "drawn_deflection_deg", "hinge_fraction"}
    """
    from jaxflight.core.aircraft import CONTROL_AXES

    r = np.asarray(aircraft.r, np.float64)
    area = np.asarray(aircraft.area, np.float64)
    incidence = np.asarray(aircraft.incidence, np.float64)
    dihedral = np.asarray(aircraft.dihedral, np.float64)
    dmix = np.asarray(aircraft.deflection_mix, np.float64)
    imix = np.asarray(aircraft.incidence_mix, np.float64)
    cl = np.asarray(aircraft.tables.cl, np.float64)
    cd = np.asarray(aircraft.tables.cd, np.float64)
    stall = np.asarray(aircraft.stall_check) > 0.5
    mass = np.asarray(aircraft.element_mass, np.float64)
    names = list(aircraft.element_names) or [f"element {i}" for i in range(r.shape[0])]
    elements = []
    for i in range(r.shape[0]):
        e = {"name": names[i], "r": r[i].tolist(), "incidence": float(incidence[i]), "dihedral": float(dihedral[i]),
             "deflection_mix": dmix[i].tolist(), "incidence_mix": imix[i].tolist(), "stall_warning": bool(stall[i])}
        a = max(float(area[i]), 0.0)
        if np.any(np.abs(cl[i]) > 0) and a > 0:
            e.update(kind="panel", span=math.sqrt(a * PANEL_ASPECT), chord=math.sqrt(a / PANEL_ASPECT))
        elif np.any(cd[i] > 0) and a > 0 and mass[i] < mass.max():  # a drag-only appendage (gear, pod)
            side = math.sqrt(a)
            e.update(kind="box", size=[side, side, side])
        else:
            others = np.delete(r[:, 0], i)
            half = float(r[i, 0] - others.min()) if others.size else 0.0
            length = 2.0 * half if half > 0 else max(math.sqrt(a * 8.0), 1.0)
            width = a / length if a > 0 else length / 8.0
            width = min(max(width, length / 20.0), length / 3.0)
            e.update(kind="body", size=[length, width, width])
        elements.append(e)
    extent = [_extent(e) for e in elements]
    lo = np.min([x[0] for x in extent], axis=0)
    hi = np.max([x[1] for x in extent], axis=0)
    return {"name": aircraft.name, "mass": float(aircraft.mass), "length": float(hi[0] - lo[0]),
            "span": float(hi[1] - lo[1]), "height": float(hi[2] - lo[2]), "elements": elements,
            "control_axes": list(CONTROL_AXES), "drawn_deflection_deg": DRAWN_DEFLECTION_DEG,
            "hinge_fraction": HINGE_FRACTION}


def _extent(e: dict):
    """Axis-aligned bounds (lo (3,), hi (3,)) of an element's drawing [m], body frame."""
    r = np.asarray(e["r"])
    if e["kind"] == "panel":
        i, d = e["incidence"], e["dihedral"]
        normal = np.array([math.sin(i), math.cos(i) * math.sin(d), math.cos(i) * math.cos(d)])
        chord = np.array([math.cos(i), -math.sin(i) * math.sin(d), -math.sin(i) * math.cos(d)])
        span = np.cross(normal, chord)
        corners = [r + a * 0.5 * e["chord"] * chord + b * 0.5 * e["span"] * span for a in (-1, 1) for b in (-1, 1)]
        return np.min(corners, axis=0), np.max(corners, axis=0)
    half = 0.5 * np.asarray(e["size"])
    return r - half, r + half
