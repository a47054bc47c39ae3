"""The Cessna 172 element model: public data with sources, written out as jaxflight/data/c172.toml.

``c172_toml(fitted)`` writes the aircraft file: the nominal model built here from published
numbers (each with its source in a comment), with the parameters that ``benchmarks/c172_jsbsim.py``
refined against JSBSim's c172x applied and marked. The file is what ``jf.load_aircraft("c172")``
reads; regenerate it with ``python benchmarks/c172_jsbsim.py --write-model``.

Frames: positions are given in JSBSim's structural frame of the c172x model (inches; x aft from
the firewall datum, y right, z up) and converted to the aircraft file's design frame (feet; x
forward, y port, z up): x_design = -x / 12, y_design = -y / 12, z_design = z / 12.

Sources (cited by key in the file):
  [POH]   Cessna Aircraft Co., Information Manual, Skyhawk Model 172P (1982): span 36 ft 1 in,
          wing area 174 ft^2, 160 hp Lycoming O-320-D2J, 75 in fixed-pitch propeller.
  [JSB]   JSBSim's c172x.xml (a 1982 172P "from publicly available data", JSBSim 1.3.3 wheel):
          metrics (wing 174 ft^2, span 36 ft, chord 4.9 ft, horizontal tail 21.9 ft^2, vertical
          tail 16.5 ft^2, tail arms 15.7 ft, aero reference point x 43.2 in, z 59.4 in), empty
          weight 1454 lb at (41.0, 0, 36.5) in with inertia (948, 1346, 1967) slug ft^2, the
          payload and fuel point masses, the thruster at z 26.6 in, control ranges.
  [A&vD]  Abbott & von Doenhoff, Theory of Wing Sections (Dover, 1959), App. IV; NACA TR-824
          (1945): NACA 2412 and 0012 section characteristics (lift slope, zero-lift angle,
          c_l,max and its angle, minimum drag) at Re = 3-6 million, smooth surface.
  [Led]   D. Lednicer, The Incomplete Guide to Airfoil Usage: Cessna 172, NACA 2412 root and tip.
  [Raym]  Raymer, Aircraft Design: A Conceptual Approach, 5th ed.: tail aspect ratios of general
          aviation aircraft (table 4.3: horizontal 3-5, vertical 1.3-2.0), plain-flap drag
          increment 1.7 (c_f/c)^1.38 sin^2(delta) (eq. 12.61), wing weight about 1.3 lb/ft^2.
  [Ander] Anderson, Fundamentals of Aerodynamics: thin-airfoil flap effectiveness
          tau = 1 - theta_f / pi + sin(theta_f) / pi, cos(theta_f) = 1 - 2 x_hinge / c.
"""

from __future__ import annotations

import math

import numpy as np

LB_PER_SLUG = 32.174048556430449  # lb (mass) per slug

# --- sections [A&vD] ---------------------------------------------------------------------------
# Piecewise-linear tables through the published characteristic values (not digitised curves):
# NACA 2412: a0 = 0.105 / deg, alpha_L0 = -2.1 deg, c_l,max = 1.60 at 16 deg, c_d,min = 0.0060,
# negative stall -1.05 near -14 deg; NACA 0012: a0 = 0.105 / deg, c_l,max = 1.40 at 16 deg
# (tail Reynolds number about 2 million), c_d,min = 0.0055.
NACA2412 = dict(
    alpha=[-20.0, -16.0, -14.0, -12.0, -10.0, -8.0, -4.0, 0.0, 4.0, 8.0, 10.0, 12.0, 14.0, 16.0, 18.0, 20.0, 24.0],
    cl=[-0.80, -0.95, -1.05, -1.04, -0.83, -0.62, -0.20, 0.22, 0.64, 1.06, 1.27, 1.43, 1.54, 1.60, 1.50, 1.30, 1.05],
    cd=[0.12, 0.05, 0.030, 0.018, 0.012, 0.0090, 0.0065, 0.0060, 0.0065, 0.0085, 0.0105, 0.0135, 0.018, 0.026,
        0.05, 0.10, 0.20],
)
NACA0012 = dict(
    alpha=[-24.0, -20.0, -18.0, -16.0, -14.0, -12.0, -8.0, -4.0, 0.0, 4.0, 8.0, 12.0, 14.0, 16.0, 18.0, 20.0, 24.0],
    cl=[-0.90, -1.00, -1.20, -1.40, -1.36, -1.24, -0.84, -0.42, 0.0, 0.42, 0.84, 1.24, 1.36, 1.40, 1.20, 1.00,
        0.90],
    cd=[0.20, 0.12, 0.08, 0.030, 0.018, 0.013, 0.0085, 0.0062, 0.0055, 0.0062, 0.0085, 0.013, 0.018, 0.030, 0.08,
        0.12, 0.20],
)


def flap_effectiveness(chord_ratio: float, viscous: float = 0.8) -> float:
    """Thin-airfoil flap effectiveness d(alpha_L0)/d(delta) [Ander], times a viscous factor."""
    theta = math.acos(1.0 - 2.0 * (1.0 - chord_ratio))
    return viscous * (1.0 - theta / math.pi + math.sin(theta) / math.pi)


def flap_rows(section: dict, chord_ratio: float, down_deg: float, up_deg: float, up_is_neutral=False):
    """(cl_down, cl_up, cd_down, cd_up): the section with a plain flap at +down_deg / -up_deg.

    C_L gets the flap's increment a0 tau delta at every angle (the blend between rows is linear
    in the control, so the surface's effect stays linear); C_D the plain-flap increment [Raym].
    """
    a0 = 0.105  # per deg [A&vD]
    tau = flap_effectiveness(chord_ratio)
    cl, cd = np.array(section["cl"]), np.array(section["cd"])

    def drag(delta):
        return 1.7 * chord_ratio**1.38 * math.sin(math.radians(delta)) ** 2

    down = (cl + a0 * tau * down_deg, cd + drag(down_deg))
    up = (cl, cd) if up_is_neutral else (cl - a0 * tau * up_deg, cd + drag(up_deg))
    return down[0], up[0], down[1], up[1]


def _table_toml(name, section, rows=None, description=""):
    lines = [f"[tables.{name}]"]
    if description:
        lines.append(f'description = "{description}"')
    fmt = lambda v: "[" + ", ".join(f"{x:.6g}" for x in v) + "]"  # noqa: E731
    lines += [f"alpha = {fmt(section['alpha'])}", f"cl = {fmt(section['cl'])}", f"cd = {fmt(section['cd'])}"]
    if rows is not None:
        cl_d, cl_u, cd_d, cd_u = rows
        lines += [f"cl_down = {fmt(cl_d)}", f"cl_up = {fmt(cl_u)}", f"cd_down = {fmt(cd_d)}", f"cd_up = {fmt(cd_u)}"]
    return "\n".join(lines) + "\n"


# --- geometry and masses -----------------------------------------------------------------------
# Wing [POH][JSB]: 36 ft span, 174 ft^2: per side an inboard panel (constant 64 in chord out to
# 100 in, 44.4 ft^2, flaps) and an outboard one (tapering to 44 in at the 216 in tip, 42.6 ft^2,
# aileron). Panel loads act at the aero reference point's x and z [JSB], at each panel's area
# centroid spanwise (50 in, 154 in). Incidence +1.5 deg at the root, -1.5 deg at the tip (washout;
# [Led] lists NACA 2412 at both), interpolated to the centroids; dihedral 1.73 deg [POH].
WING_SPAN_FT = 36.0
WING_AREA_FT2 = 174.0
WING_AR = WING_SPAN_FT**2 / WING_AREA_FT2  # 7.45
X_ARP, Z_ARP = 43.2, 59.4  # in [JSB]


def incidence_at(y_in):
    return 1.5 - 3.0 * (y_in / 216.0)


PANELS = [  # name, y centroid [in] (structural, + right), area [ft^2], table, control mix
    ("port aileron", -154.4, 42.6, "naca2412_aileron", {"aileron": 1.0}),
    ("port flap", -50.0, 44.4, "naca2412_flap", {"flap": 1.0}),
    ("starboard flap", 50.0, 44.4, "naca2412_flap", {"flap": 1.0}),
    ("starboard aileron", 154.4, 42.6, "naca2412_aileron", {"aileron": -1.0}),
]
DIHEDRAL_DEG = 1.73
# Tails [JSB]: horizontal 21.9 ft^2 and vertical 16.5 ft^2, 15.7 ft behind the aero reference
# point (x = 231.6 in). Horizontal tail as two panels, aspect ratio 4 [Raym] (span 9.36 ft, panel
# centroids 28 in out), at the tail cone, z = 30 in (estimated from the three-view); fin area
# centroid 2 ft above it, z = 54 in, aspect ratio 2.0 (effective, with the end-plate effect of
# fuselage and stabiliser) [Raym].
X_TAIL = X_ARP + 15.7 * 12.0
HTAIL_AREA, VTAIL_AREA = 21.9, 16.5
HTAIL_AR, VTAIL_AR = 4.0, 2.0
SPAN_EFFICIENCY = 0.8  # Oswald-type factor of a strut-braced high wing (one number for all surfaces)
# Controls [JSB] (ranges) with chord ratios estimated from the three-view: elevator c_f/c 0.45,
# +1 = 23 deg down, -1 = 28 deg up (the command scale of c172x; its actuator stops at 19.5 deg);
# aileron 0.25, +15 / -20 deg; rudder 0.40, +-16 deg; flaps (single slotted) 30 deg down.
ELEVATOR = (0.45, 23.0, 28.0)
AILERON = (0.25, 15.0, 20.0)
RUDDER = (0.40, 16.0, 16.0)
FLAP_DCL_30 = 1.1  # section C_L increment of the 30 deg slotted flap (estimate; not validated here)

# Masses [JSB] (lb, structural in): the loading of c172x as shipped (2480 lb, two pilots, two
# passengers, luggage, full tanks and its 80 lb "PesticideBomb" point mass 12 ft out on the right
# wing, here split symmetrically, see below).
EMPTY = (1454.0, (41.0, 0.0, 36.5), (948.0, 1346.0, 1967.0))  # lb, in, slug ft^2 about the empty CG
POINT_MASSES = [("pilot", 190.0, (36.0, -14.0, 24.0)), ("copilot", 140.0, (36.0, 14.0, 24.0)),
                ("passenger 1", 130.0, (60.0, -14.0, 24.0)), ("passenger 2", 106.0, (60.0, 14.0, 24.0)),
                ("luggage", 120.0, (95.0, 0.0, 24.0)),
                # c172x's 80 lb "PesticideBomb" sits 144 in out on the right wing (CG 4.2 in right of the
                # centreline). Split here into two 40 lb masses at +-144 in: the same roll inertia, the CG on
                # the centreline. jaxflight's thrust acts through the CG while c172x's propeller is on the
                # centreline, so with the offset CG the drag and thrust lines would differ by 4.2 in, a yaw
                # moment the element model could only balance with sideslip (tried: 3-8 deg at 40-60 m/s).
                ("pesticide bomb, left half", 40.0, (41.0, -144.0, 36.0)),
                ("pesticide bomb, right half", 40.0, (41.0, 144.0, 36.0))]
TANKS = [("fuel left", 130.0, (48.0, -112.0, 59.4)), ("fuel right", 130.0, (48.0, 112.0, 59.4))]
TANK_RADIUS_IN = 29.4  # [JSB]; JSBSim gives a tank's contents the inertia 2/5 m r^2 (a sphere)
# Structure carried by the lifting elements (estimates, [Raym] about 1.3 lb/ft^2 of wing): wing
# panels 55 lb each, horizontal tail panels 14 lb, fin 16 lb; the rest of the empty weight is the
# "airframe" element, placed and given the local inertia that keep the empty aircraft's CG and
# inertia those of [JSB].
PANEL_MASS, HTAIL_MASS, FIN_MASS = 55.0, 14.0, 16.0
# Parasite drag of fuselage, landing gear, struts, cowling and cooling (estimate): frontal area
# 14 ft^2 with C_D 0.30, a drag area of 4.2 ft^2, on the airframe element (near the CG).
FUSELAGE = (14.0, 0.30)
# Engine [POH][JSB]: 160 hp; propeller efficiency 0.8 (typical cruise value); the static thrust,
# throttle and blend exponents come from c172x's engine and propeller (the fit, see below).
ENGINE = dict(power=160.0, propeller_efficiency=0.8, static_thrust=420.0, throttle_exponent=1.8,
              propeller_exponent=4.0, thrust_lapse=1.0)


def _design(p):
    x, y, z = p
    return (-x / 12.0, -y / 12.0, z / 12.0)


def _elements():
    """(name, mass lb, structural position in, local inertia lb ft^2, extra fields) of every element."""
    els = []
    for name, y, area, table, mix in PANELS:
        chord_ft = area / 9.0
        span_ft = 8.33 if "flap" in name else 9.67
        local = (PANEL_MASS * span_ft**2 / 12, PANEL_MASS * chord_ft**2 / 12, PANEL_MASS * (span_ft**2 + chord_ft**2) / 12)
        port = y < 0
        els.append(dict(name=name, mass=PANEL_MASS, pos=(X_ARP, y, Z_ARP), inertia=local,
                        incidence=-incidence_at(abs(y)), dihedral=-DIHEDRAL_DEG if port else DIHEDRAL_DEG,
                        area=area, table=table, stall=True, deflection=mix, ar=WING_AR))
    half_span_in = math.sqrt(HTAIL_AR * HTAIL_AREA) * 12.0 / 2.0
    for name, sign in (("port elevator", -1.0), ("starboard elevator", 1.0)):
        local = (HTAIL_MASS * (half_span_in / 12) ** 2 / 12, HTAIL_MASS * 2.3**2 / 12, HTAIL_MASS * (half_span_in / 12) ** 2 / 12)
        els.append(dict(name=name, mass=HTAIL_MASS, pos=(X_TAIL, sign * half_span_in / 2.0, 30.0), inertia=local,
                        incidence=0.0, dihedral=0.0, area=HTAIL_AREA / 2.0, table="naca0012_elevator",
                        deflection={"elevator": 1.0}, ar=HTAIL_AR))
    els.append(dict(name="fin", mass=FIN_MASS, pos=(X_TAIL, 0.0, 54.0), inertia=(FIN_MASS * 5.0**2 / 12, 1.0, 1.0),
                    incidence=0.0, dihedral=90.0, area=VTAIL_AREA, table="naca0012_rudder",
                    deflection={"rudder": 1.0}, ar=VTAIL_AR))
    # the airframe: empty weight minus the lifting elements' structure, keeping the empty CG and inertia
    m_e, p_e, j_e = EMPTY
    lifting = list(els)
    m_air = m_e - sum(e["mass"] for e in lifting)
    p_air = tuple((m_e * p_e[i] - sum(e["mass"] * e["pos"][i] for e in lifting)) / m_air for i in range(3))
    j_target = np.array(j_e) * LB_PER_SLUG  # lb ft^2 about the empty CG
    j_other = np.zeros(3)
    for e in lifting + [dict(mass=m_air, pos=p_air, inertia=(0.0, 0.0, 0.0))]:
        r = (np.array(e["pos"]) - np.array(p_e)) / 12.0
        j_other += e["mass"] * np.array([r[1] ** 2 + r[2] ** 2, r[0] ** 2 + r[2] ** 2, r[0] ** 2 + r[1] ** 2])
        j_other += np.array(e["inertia"])
    area, cd = FUSELAGE
    els.append(dict(name="airframe", mass=m_air, pos=p_air, inertia=tuple(j_target - j_other), incidence=0.0,
                    dihedral=0.0, area=area, drag=cd))
    for name, m, p in POINT_MASSES:
        els.append(dict(name=name, mass=m, pos=p, inertia=(0.0, 0.0, 0.0)))
    r2 = (TANK_RADIUS_IN / 12.0) ** 2
    for name, m, p in TANKS:
        els.append(dict(name=name, mass=m, pos=p, inertia=(0.4 * m * r2,) * 3))
    return els


#: parameters refined against JSBSim's c172x by ``benchmarks/c172_jsbsim.py`` (None: nominal).
FITTED = None


def c172_toml(fitted: dict | None = None, note: str = "") -> str:
    """The aircraft file text; ``fitted``: {"engine": {...}, "cl_scale": {group: s}, "cd_scale": {...},
    "incidence_deg": {group: d}, "control_gain": {control: g}} from the JSBSim refinement."""
    fitted = fitted or {}
    eng = dict(ENGINE, **fitted.get("engine", {}))
    groups = {"inner wing": ("port flap", "starboard flap"), "outer wing": ("port aileron", "starboard aileron"),
              "elevator": ("port elevator", "starboard elevator"), "fin": ("fin",), "airframe": ("airframe",)}
    group_of = {n: g for g, names in groups.items() for n in names}
    out = [
        "# Cessna 172P Skyhawk as jaxflight elements. Generated by benchmarks/c172_model.py (sources: its",
        "# docstring, cited here by key: [POH] Cessna 172P information manual, [JSB] JSBSim c172x.xml,",
        "# [A&vD] Abbott & von Doenhoff / NACA TR-824, [Led] Lednicer's airfoil guide, [Raym] Raymer,",
        "# [Ander] Anderson). Refined against JSBSim's c172x by benchmarks/c172_jsbsim.py, which also",
        "# validates it (docs/aircraft_models.md); 'fitted' marks every number the refinement changed.",
    ]
    if note:
        out += [f"# {line}" for line in note.splitlines()]
    out += ['name = "c172"',
            'description = "Cessna 172P element model: public geometry, NACA 2412 / 0012 sections, refined against JSBSim c172x"',
            "", "[units]", 'length = "ft"', 'mass = "lb"', 'force = "lbf"', 'angle = "deg"', 'power = "hp"', "",
            "[propulsion]",
            "# 160 hp [POH]; eta 0.8 (typical); static thrust, throttle and blend exponents fitted to c172x's",
            "# engine and propeller thrust at 1000 m (benchmarks/c172_jsbsim.py, thrust map).",
            f"power = {eng['power']:.6g}",
            f"static_thrust = {eng['static_thrust']:.6g}" + ("  # fitted" if "static_thrust" in fitted.get("engine", {}) else ""),
            f"propeller_efficiency = {eng['propeller_efficiency']:.6g}" + ("  # fitted" if "propeller_efficiency" in fitted.get("engine", {}) else ""),
            f"throttle_exponent = {eng['throttle_exponent']:.6g}" + ("  # fitted" if "throttle_exponent" in fitted.get("engine", {}) else ""),
            f"propeller_exponent = {eng['propeller_exponent']:.6g}" + ("  # fitted" if "propeller_exponent" in fitted.get("engine", {}) else ""),
            f"thrust_lapse = {eng['thrust_lapse']:.6g}", ""]
    cl_scale = fitted.get("cl_scale", {})
    cd_scale = fitted.get("cd_scale", {})
    gain = fitted.get("control_gain", {})
    inc = fitted.get("incidence_deg", {})

    def scaled(section, rows, group):
        s, d = cl_scale.get(group, 1.0), cd_scale.get(group, 1.0)
        sec = dict(alpha=section["alpha"], cl=list(np.array(section["cl"]) * s), cd=list(np.array(section["cd"]) * d))
        if rows is None:
            return sec, None
        return sec, (rows[0] * s, rows[1] * s, rows[2] * d, rows[3] * d)

    def mark(group, what):
        return f" (fitted: C_L x {cl_scale[group]:.4g})" if what == "cl" and group in cl_scale else ""

    def cd_mark(group):
        return f", C_D x {cd_scale[group]:.4g} (fitted)" if group in cd_scale else ""

    ch, dn, upd = AILERON
    sec, rows = scaled(NACA2412, flap_rows(NACA2412, ch, dn, upd), "outer wing")
    out.append(_table_toml("naca2412_aileron", sec, rows,
                           f"NACA 2412 [A&vD] with a plain aileron c_f/c = {ch}: down row +{dn} deg, up row -{upd} deg"
                           + mark("outer wing", "cl") + cd_mark("outer wing")))
    flap = list(np.array(NACA2412["cl"]) + FLAP_DCL_30), list(NACA2412["cl"]), \
        list(np.array(NACA2412["cd"]) + 1.7 * 0.3**1.38 * math.sin(math.radians(30.0)) ** 2), list(NACA2412["cd"])
    sec, rows = scaled(NACA2412, tuple(np.array(r) for r in flap), "inner wing")
    out.append(_table_toml("naca2412_flap", sec, rows,
                           f"NACA 2412 [A&vD]; down row: 30 deg slotted flap, C_L + {FLAP_DCL_30} (estimate); no up row"
                           + mark("inner wing", "cl") + cd_mark("inner wing")))
    ch, dn, upd = ELEVATOR
    sec, rows = scaled(NACA0012, flap_rows(NACA0012, ch, dn, upd), "elevator")
    out.append(_table_toml("naca0012_elevator", sec, rows,
                           f"NACA 0012 [A&vD] with an elevator c_f/c = {ch}: down row +{dn} deg, up row -{upd} deg"
                           + mark("elevator", "cl") + cd_mark("elevator")))
    ch, dn, upd = RUDDER
    sec, rows = scaled(NACA0012, flap_rows(NACA0012, ch, dn, upd), "fin")
    out.append(_table_toml("naca0012_rudder", sec, rows,
                           f"NACA 0012 [A&vD] with a rudder c_f/c = {ch}: +-{dn} deg (+ rudder: yaw right)"
                           + mark("fin", "cl") + cd_mark("fin")))
    out.append("# Design frame: JSBSim's structural frame of c172x turned to x forward, y port, z up, in feet.")
    for e in _elements():
        out.append("[[elements]]")
        out.append(f'name = "{e["name"]}"')
        pos = _design(e["pos"])
        out.append(f"mass = {e['mass']:.6g}")
        out.append("position = [" + ", ".join(f"{c:.6g}" for c in pos) + "]")
        out.append("inertia = [" + ", ".join(f"{c:.6g}" for c in e["inertia"]) + "]")
        if "table" in e:
            g = group_of[e["name"]]
            i_deg = e["incidence"] + inc.get(g, 0.0)  # the file's sign (-geometric), as the fit adds it
            out.append(f"incidence = {i_deg:.6g}" + (f"  # fitted: {inc[g]:+.3f} deg" if g in inc else ""))
            out.append(f"dihedral = {e['dihedral']:.6g}")
            out.append(f"area = {e['area']:.6g}")
            out.append(f'table = "{e["table"]}"')
            out.append(f"aspect_ratio = {e['ar']:.6g}")
            out.append(f"span_efficiency = {SPAN_EFFICIENCY}")
            if e.get("stall"):
                out.append("stall_warning = true")
            mix = {k: v * gain.get(k, 1.0) for k, v in e["deflection"].items()}
            out.append("deflection = { " + ", ".join(f"{k} = {v:.6g}" for k, v in mix.items()) + " }"
                       + ("  # fitted gain" if any(k in gain for k in e["deflection"]) else ""))
        elif "drag" in e:
            s = cd_scale.get("airframe", 1.0)
            out.append(f"area = {e['area']:.6g}")
            out.append(f"drag_coefficient = {e['drag'] * s:.6g}" + (f"  # fitted: x {s:.4g}" if "airframe" in cd_scale else ""))
        else:
            out.append('table = "none"')
        out.append("")
    return "\n".join(out)
