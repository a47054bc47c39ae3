"""Parameter fitting: identify aircraft parameters from flight records through the simulator.

``fit(aircraft, records, free=...)`` adjusts the chosen parameters of an
element-based aircraft so that simulated outputs match measured ones, by
weighted least squares over *multiple-shooting segments*:

* each record is cut into segments of ``segment_length`` samples; the state at
  the start of every segment, z = (h, u, v, w, roll, pitch, heading, p, q, r)
  (altitude [m], body-frame velocity [m/s] and rates [rad/s] in the library's
  body axes x fwd / y port / z up, aerospace Euler angles [rad]), is an extra
  free variable, initialised from the measurements at that sample;
* residuals are (simulated - measured) / noise for every measured sample and
  channel (angles wrapped), plus continuity residuals (state at the end of
  segment j minus z of segment j + 1) / ``continuity_sigma``, plus priors
  (parameter - nominal) / prior sigma;
* all segments of all records are simulated at once (``jax.vmap``); the
  Jacobian of each segment with respect to the aircraft parameters and its own
  initial state comes from ``jax.jacfwd`` through the rollout, and the normal
  equations J^T W J, J^T W r are assembled from the per-segment blocks;
* optimisation: a few Gauss-Newton steps on the segment states alone, then
  Adam (optax) on everything with relaxed continuity, then Levenberg-Marquardt
  (default) or L-BFGS (``optax.lbfgs``) to the optimum; bounds are enforced by
  projection after every step;
* uncertainties: the Gauss-Newton covariance (J^T W J)^-1 at the optimum
  (priors included), marginal block of the aircraft parameters. It assumes
  the stated noise levels are right and the model class is correct; with
  ``covariance_scale="residual"`` it is multiplied by the reduced chi^2.

Free parameters (``free=`` names; natural units as reported in ``FitResult.params``):

===============  ===========  ===================================================================
name             per          meaning
===============  ===========  ===================================================================
cl_scale         group        multiplier on C_L of the group's tables (all angles and flap states)
cd_scale         group        multiplier on C_D
cl_offset        group        added to C_L (not for symmetric tables, whose C_L is odd)
cd_offset        group        added to C_D
cl_table         group/knot   added to each C_L table value (``table_states``, real breakpoints)
cd_table         group/knot   added to each C_D table value
incidence        group        added to the elements' incidence [rad]
control_gain     control      multiplier on each control's deflection/rotation mix
thrust           -            max_thrust [N]
mass             -            total mass [kg]: all element masses and local inertias scale together
cg               x, y, z      centre of gravity, design frame [m]: moves the mass-only ("ballast")
                              element, so aerodynamic geometry stays put
inertia          xx, yy, zz   diagonal of the inertia tensor about the CG [kg m^2]: changes the
                              ballast element's local inertia
tables           (alias)      cl_scale + cd_scale
===============  ===========  ===================================================================

*Groups* collect elements that share a parameter: ``groups="auto"`` joins
mirror pairs by name ("port aileron" + "starboard aileron" -> "aileron"),
``"element"`` gives each element its own, or pass a mapping
``{"wing": ["port aileron", ...], "tail": [4, 5]}`` (names or indices).
Elements without aerodynamic force are left out of table and incidence groups.

The simulator is run in float64 (``jax.enable_x64``) whatever the caller's
setting; the fitted aircraft comes back in the caller's default dtype. Calm
air and the ISA atmosphere (or ``atmosphere=``) are assumed.
"""

from __future__ import annotations

import dataclasses
import math
import re
import time as _time
from typing import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxflight.core.compilation import lazy_jit
from jaxflight.core.aircraft import CONTROL_AXES, Aircraft, mass_properties
from jaxflight.core.atmosphere import ISA
from jaxflight.identification.records import (
    ANGLE_CHANNELS,
    CONTROL_CHANNELS,
    OUTPUT_CHANNELS,
    FlightRecord,
    measure,
    validate_record,
)
from jaxflight.core.dynamics import unflatten_state
from jaxflight.core.stepping import Flight, ScheduledControls, fly, start
from jaxflight.core.state import Controls, State, euler_from_quaternion, quaternion_from_euler

FREE_KINDS = ("cl_scale", "cd_scale", "cl_offset", "cd_offset", "cl_table", "cd_table", "incidence",
              "control_gain", "thrust", "mass", "cg", "inertia")
ALIASES = {"tables": ("cl_scale", "cd_scale")}
#: order of application (tables, geometry, propulsion, then mass properties).
_ORDER = FREE_KINDS

#: the segment state z, its unit and default normalisation scale.
STATE_NAMES = ("h", "u", "v", "w", "roll", "pitch", "heading", "p", "q", "r")
STATE_SCALE = np.array([2.0, 0.5, 0.5, 0.5, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01])
#: default continuity sigma per state component (natural units): well below the
#: sensors' noise, so segments join nearly as in single shooting.
#: (Stiffer values, 1e-5 rad, made Levenberg-Marquardt crawl along ill-conditioned valleys.)
CONTINUITY_SIGMA = np.array([1e-2, 1e-2, 1e-2, 1e-2, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4])
#: weak prior on segment states around their initial guess (keeps unobservable ones, e.g. heading, finite).
STATE_PRIOR_SIGMA = STATE_SCALE * 1e3
#: central-difference step (normalised units) for jacobian="central".
FD_STEP = 1e-5
_DEBUG = False
_ANGLE_STATE = np.array([0, 0, 0, 0, 1, 1, 1, 0, 0, 0], bool)

#: default prior sigma (natural units) and bounds of each kind; relative ones are "x nominal".
DEFAULT_PRIOR = {"cl_scale": 0.3, "cd_scale": 0.5, "cl_offset": 0.2, "cd_offset": 0.02, "cl_table": 0.2,
                 "cd_table": 0.02, "incidence": math.radians(3.0), "control_gain": 0.3, "thrust": ("rel", 0.3),
                 "mass": ("rel", 0.2), "cg": 0.3, "inertia": ("rel", 0.3)}
DEFAULT_BOUNDS = {"cl_scale": (0.2, 5.0), "cd_scale": (0.1, 10.0), "cl_offset": (-2.0, 2.0),
                  "cd_offset": (-0.5, 0.5), "cl_table": (-3.0, 3.0), "cd_table": (-1.0, 1.0),
                  "incidence": (-0.3, 0.3), "control_gain": (0.1, 3.0), "thrust": ("rel", 0.1, 5.0),
                  "mass": ("rel", 0.3, 3.0), "cg": ("abs+", -2.0, 2.0), "inertia": ("rel", 0.2, 5.0)}


class FitError(ValueError):
    """Bad fit configuration (unknown parameter, empty group, no ballast element, ...)."""


# ----------------------------------------------------------------------------- parameters


@dataclasses.dataclass(frozen=True)
class _Block:
    kind: str
    labels: tuple
    nominal: np.ndarray
    scale: np.ndarray
    prior_sigma: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    basis: np.ndarray | None = None  # kind-specific matrix (see _apply_params)


def _parse_free(free) -> tuple:
    if isinstance(free, str):
        free = [f.strip() for f in free.split(",") if f.strip()]
    out = []
    for f in free:
        for k in ALIASES.get(f, (f,)):
            if k not in FREE_KINDS:
                raise FitError(f"unknown free parameter {k!r}; use any of {', '.join(FREE_KINDS + tuple(ALIASES))}")
            if k not in out:
                out.append(k)
    if not out:
        raise FitError("free is empty: name at least one parameter to fit, e.g. free='tables,mass'")
    return tuple(k for k in _ORDER if k in out)


def _has_aero(ac: Aircraft) -> np.ndarray:
    cl = np.asarray(ac.tables.cl)
    cd = np.asarray(ac.tables.cd)
    area = np.asarray(ac.area)
    return (area > 0) & ((np.abs(cl).max(axis=(1, 2)) > 0) | (np.abs(cd).max(axis=(1, 2)) > 0))


_SIDE = re.compile(r"^(port|starboard|left|right|stbd)[ _-]+|[ _-]+(port|starboard|left|right|stbd|l|r)$",
                   re.IGNORECASE)


def element_groups(aircraft: Aircraft, groups="auto") -> dict:
    """Element groups for per-group parameters: name -> tuple of element indices.

    Args:
      groups: "auto" (mirror pairs joined by name), "element" (one each), or a
        mapping name -> element names or indices.
    """
    names = list(aircraft.element_names) or [f"element{i}" for i in range(aircraft.num_elements)]
    if isinstance(groups, str):
        if groups == "element":
            return {n: (i,) for i, n in enumerate(names)}
        if groups != "auto":
            raise FitError(f"groups={groups!r}: use 'auto', 'element' or a mapping name -> elements")
        out: dict = {}
        for i, n in enumerate(names):
            key = _SIDE.sub("", n.strip()) or n
            out.setdefault(key, ())
            out[key] = out[key] + (i,)
        return out
    out = {}
    for gname, members in groups.items():
        idx = []
        for mbr in members:
            if isinstance(mbr, (int, np.integer)):
                if not 0 <= int(mbr) < len(names):
                    raise FitError(f"group {gname!r}: element index {mbr} out of range 0..{len(names) - 1}")
                idx.append(int(mbr))
            elif mbr in names:
                idx.append(names.index(mbr))
            else:
                raise FitError(f"group {gname!r}: no element named {mbr!r}; elements: {', '.join(names)}")
        if not idx:
            raise FitError(f"group {gname!r} is empty")
        out[gname] = tuple(idx)
    return out


def _ballast_index(ac: Aircraft) -> int:
    """The element whose mass 'cg' / 'inertia' move: the heaviest mass-only one, else the heaviest drag-only one.

    (A drag-only element, such as the fuselage drag element, carries its drag with it: its arm
    moves by the CG change, a small effect the fitted model and ``apply_parameters`` share.)
    """
    inert = ~_has_aero(ac)
    if not inert.any():
        inert = (np.abs(np.asarray(ac.tables.cl)).max(axis=(1, 2)) == 0) & (np.asarray(ac.element_mass) > 0)
    if not inert.any():
        raise FitError("free 'cg' / 'inertia' move or reshape a mass-only element (table = \"none\"), and this "
                       "aircraft has none; add one (e.g. the fuselage or a ballast point with table = \"none\")")
    masses = np.where(inert, np.asarray(ac.element_mass), -np.inf)
    return int(np.argmax(masses))


def _resolve(spec, nominal):
    if isinstance(spec, tuple) and spec and spec[0] == "rel":
        return np.abs(nominal) * spec[1]
    return np.full_like(nominal, float(spec))


def _bounds(kind, nominal, user):
    spec = user if user is not None else DEFAULT_BOUNDS[kind]
    if isinstance(spec, tuple) and spec and spec[0] == "rel":
        lo, hi = nominal * spec[1], nominal * spec[2]
    elif isinstance(spec, tuple) and spec and spec[0] == "abs+":
        lo, hi = nominal + spec[1], nominal + spec[2]
    else:
        lo, hi = np.broadcast_to(np.asarray(spec[0], float), nominal.shape), np.broadcast_to(
            np.asarray(spec[1], float), nominal.shape)
    return np.minimum(lo, hi).astype(float), np.maximum(lo, hi).astype(float)


def _make_blocks(ac: Aircraft, free: tuple, groups, priors: Mapping, bounds: Mapping, table_states) -> list:
    grp = element_groups(ac, groups)
    aero = _has_aero(ac)
    cl = np.asarray(ac.tables.cl)
    cd = np.asarray(ac.tables.cd)
    sym = np.asarray(ac.tables.symmetric) > 0.5
    knots = np.asarray(ac.tables.knots)
    amax = np.asarray(ac.tables.alpha_max)
    E = ac.num_elements
    blocks = []
    for kind in free:
        basis = None
        if kind in ("cl_scale", "cd_scale", "cl_offset", "cd_offset", "incidence"):
            coef = cl if kind.startswith("cl") else cd
            rows, labels = [], []
            for gname, idx in grp.items():
                idx = [i for i in idx if aero[i]]
                if kind != "incidence":
                    idx = [i for i in idx if np.abs(coef[i]).max() > 0]
                if kind == "cl_offset":
                    idx = [i for i in idx if not sym[i]]
                if not idx:
                    continue
                row = np.zeros(E)
                row[idx] = 1.0
                rows.append(row)
                labels.append(f"{kind}[{gname}]")
            if not rows:
                raise FitError(f"free '{kind}': no element group it can act on (groups: {', '.join(grp)})")
            basis = np.stack(rows)
            nominal = np.ones(len(rows)) if kind.endswith("scale") else np.zeros(len(rows))
        elif kind in ("cl_table", "cd_table"):
            coef = cl if kind == "cl_table" else cd
            cols, labels = [], []
            states = [("neutral", "down", "up").index(s) for s in table_states]
            for gname, idx in grp.items():
                idx = [i for i in idx if aero[i] and np.abs(coef[i]).max() > 0]
                if not idx:
                    continue
                k_real = [int(np.sum(knots[i] <= amax[i] + 1e-9)) for i in idx]
                if len({tuple(knots[i][:k]) for i, k in zip(idx, k_real)}) != 1:
                    raise FitError(f"free '{kind}': group {gname!r} mixes tables with different breakpoints; "
                                   "use groups='element' or regroup")
                kr = k_real[0]
                for s in states:
                    if sym[idx[0]] and s != 0:
                        continue
                    for k in range(kr):
                        col = np.zeros((E, 3, knots.shape[1]))
                        for i in idx:
                            col[i, s, k] = 1.0
                            if k == kr - 1:
                                col[i, s, kr:] = 1.0  # padded breakpoints follow the last real one
                        cols.append(col.reshape(-1))
                        labels.append(f"{kind}[{gname},{('neutral', 'down', 'up')[s]},{knots[idx[0], k]:g}deg]")
            if not cols:
                raise FitError(f"free '{kind}': no element group it can act on")
            basis = np.stack(cols)
            nominal = np.zeros(len(cols))
        elif kind == "control_gain":
            mix = np.abs(np.asarray(ac.deflection_mix)) + np.abs(np.asarray(ac.incidence_mix))
            used = [j for j in range(len(CONTROL_AXES)) if mix[:, j].max() > 0]
            basis = np.zeros((len(used), len(CONTROL_AXES)))
            for r, j in enumerate(used):
                basis[r, j] = 1.0
            labels = [f"control_gain[{CONTROL_AXES[j]}]" for j in used]
            nominal = np.ones(len(used))
        elif kind == "thrust":
            if float(ac.max_thrust) > 0.0:  # the seed's constant-thrust engine: its full-throttle thrust [N]
                labels, nominal = ["max_thrust"], np.array([float(ac.max_thrust)])
            else:  # a propeller: one factor on its power and static thrust (thrust x factor at every speed)
                labels, nominal = ["thrust_scale"], np.array([1.0])
        elif kind == "mass":
            labels, nominal = ["mass"], np.array([float(ac.mass)])
        elif kind == "cg":
            _ballast_index(ac)
            labels, nominal = ["cg_x", "cg_y", "cg_z"], np.asarray(ac.cg, float).copy()
        elif kind == "inertia":
            _ballast_index(ac)
            labels, nominal = ["Ixx", "Iyy", "Izz"], np.diag(np.asarray(ac.inertia, float)).copy()
        else:  # pragma: no cover
            raise FitError(kind)
        prior = priors.get(kind, DEFAULT_PRIOR[kind])
        if (isinstance(prior, tuple) and prior and prior[0] == "rel") or np.ndim(prior) == 0:
            prior_sigma = _resolve(prior, nominal)
        else:
            prior_sigma = np.broadcast_to(np.asarray(prior, float), nominal.shape).copy()
        if np.any(~(prior_sigma > 0)):
            raise FitError(f"prior sigma of '{kind}' must be > 0 (use math.inf for none), got {prior}")
        scale = _resolve(DEFAULT_PRIOR[kind], nominal)
        scale = np.where(scale > 0, scale, 1.0)
        lo, hi = _bounds(kind, nominal, bounds.get(kind))
        blocks.append(_Block(kind, tuple(labels), nominal.astype(float), scale.astype(float),
                             prior_sigma.astype(float), lo, hi, basis))
    return blocks


def _apply_params(ac: Aircraft, values: dict, basis: dict, ballast: int) -> Aircraft:
    """The aircraft with parameter ``values`` (kind -> natural-unit array) applied (traceable)."""
    tables = ac.tables
    cl, cd = tables.cl, tables.cd
    if "cl_scale" in values:
        cl = cl * (1.0 + (values["cl_scale"] - 1.0) @ basis["cl_scale"])[:, None, None]
    if "cd_scale" in values:
        cd = cd * (1.0 + (values["cd_scale"] - 1.0) @ basis["cd_scale"])[:, None, None]
    if "cl_offset" in values:
        cl = cl + (values["cl_offset"] @ basis["cl_offset"])[:, None, None]
    if "cd_offset" in values:
        cd = cd + (values["cd_offset"] @ basis["cd_offset"])[:, None, None]
    if "cl_table" in values:
        cl = cl + (values["cl_table"] @ basis["cl_table"]).reshape(cl.shape)
    if "cd_table" in values:
        cd = cd + (values["cd_table"] @ basis["cd_table"]).reshape(cd.shape)
    ac = ac.replace(tables=tables.replace(cl=cl, cd=cd))
    if "incidence" in values:
        ac = ac.replace(incidence=ac.incidence + values["incidence"] @ basis["incidence"])
    if "control_gain" in values:
        gain = 1.0 + (values["control_gain"] - 1.0) @ basis["control_gain"]
        ac = ac.replace(deflection_mix=ac.deflection_mix * gain, incidence_mix=ac.incidence_mix * gain)
    if "thrust" in values:
        if float(ac.max_thrust) > 0.0:
            ac = ac.replace(max_thrust=values["thrust"][0])
        else:
            ac = ac.replace(power=ac.power * values["thrust"][0], static_thrust=ac.static_thrust * values["thrust"][0])
    m, pos, loc = ac.element_mass, ac.element_position, ac.element_inertia
    if "mass" in values:
        s = values["mass"][0] / jnp.sum(m)
        m, loc = m * s, loc * s
    if "cg" in values:
        total = jnp.sum(m)
        cg_now = jnp.sum(m[:, None] * pos, axis=0) / total
        shift = (values["cg"] - cg_now) * total / m[ballast]
        pos = pos.at[ballast].add(shift)
    if "inertia" in values:
        _, _, _, inertia = mass_properties(m, pos, loc)
        loc = loc.at[ballast].add(values["inertia"] - jnp.diagonal(inertia))
    return ac.replace(element_mass=m, element_position=pos, element_inertia=loc).with_mass_properties()


_LABEL_KIND = {"max_thrust": "thrust", "thrust_scale": "thrust", "mass": "mass", "cg_x": "cg", "cg_y": "cg", "cg_z": "cg", "Ixx": "inertia",
               "Iyy": "inertia", "Izz": "inertia"}


def _kind_of(label: str) -> str:
    kind = _LABEL_KIND.get(label, label.split("[")[0])
    if kind not in FREE_KINDS:
        raise FitError(f"unknown parameter label {label!r}; labels look like 'cl_scale[wing]', 'mass', 'cg_x', "
                       "'Iyy', 'max_thrust' (see FitResult.labels)")
    return kind


def apply_parameters(aircraft: Aircraft, params: Mapping[str, float], *, groups="auto",
                     table_states=("neutral",)) -> Aircraft:
    """``aircraft`` with parameters set by label (as in ``FitResult.params``), others nominal.

    Example: ``apply_parameters(ac, {"cl_scale[wing]": 1.04, "mass": 1.03 * float(ac.mass),
    "cg_x": float(ac.cg[0]) + 0.05}, groups={"wing": [0, 1, 2, 3]})`` makes a
    perturbed "true" aircraft for a synthetic identification test.
    """
    kinds = _parse_free(sorted({_kind_of(k) for k in params}, key=FREE_KINDS.index))
    blocks = _make_blocks(aircraft, kinds, groups, {}, {}, tuple(table_states))
    known = {lbl for b in blocks for lbl in b.labels}
    for k in params:
        if k not in known:
            raise FitError(f"parameter {k!r} does not exist with these groups; available: {', '.join(sorted(known))}")
    values = {}
    for b in blocks:
        values[b.kind] = jnp.asarray([float(params.get(lbl, nom)) for lbl, nom in zip(b.labels, b.nominal)],
                                     jnp.asarray(aircraft.mass).dtype)
    ballast = _ballast_index(aircraft) if {"cg", "inertia"} & set(kinds) else 0
    basis = {b.kind: jnp.asarray(b.basis, jnp.asarray(aircraft.mass).dtype) for b in blocks if b.basis is not None}
    return _apply_params(aircraft, values, basis, ballast)


# ----------------------------------------------------------------------------- segment states


def state_from_z(z) -> State:
    """A ``State`` (position x = y = 0) from the segment state z (10,) (see the module doc)."""
    q = quaternion_from_euler(z[4], z[5], z[6])
    from jaxflight.core.vecmath import quat_rotate

    vw = quat_rotate((q[0], q[1], q[2], q[3]), (z[1], z[2], z[3]))
    zero = jnp.zeros_like(z[0])
    return State(jnp.stack([zero, zero, z[0]]), jnp.stack(vw), q, z[7:10], jnp.asarray(0, jnp.int32))


def z_from_state(state: State):
    """The segment state z (10,) of a ``State``."""
    from jaxflight.core.vecmath import quat_rotate_inverse, unstack

    q = state.quaternion
    vb = quat_rotate_inverse((q[0], q[1], q[2], q[3]), unstack(state.velocity))
    roll, pitch, heading = euler_from_quaternion(q)
    return jnp.concatenate([state.position[2:3], jnp.stack(vb), jnp.stack([roll, pitch, heading]),
                            state.angular_velocity])


def _guess_z(rec: FlightRecord, k: int, defaults: Mapping) -> np.ndarray:
    """Initial guess of the segment state at sample k from the measurements there."""
    o = rec.outputs

    def get(c, default):
        return float(o[c][k]) if c in o else float(defaults.get(c, default))

    speed = get("airspeed", 50.0)
    pitch_meas = "pitch" in o
    gamma = math.asin(max(-1.0, min(1.0, get("climb_rate", 0.0) / max(speed, 1.0))))
    if "alpha" in o:
        alpha = float(o["alpha"][k])
    elif pitch_meas:
        alpha = float(o["pitch"][k]) - gamma
    else:
        alpha = float(defaults.get("alpha", 0.03))
    pitch = float(o["pitch"][k]) if pitch_meas else alpha + gamma
    beta = get("beta", 0.0)
    u = speed * math.cos(alpha) * math.cos(beta)
    v_frd, w_frd = speed * math.sin(beta), speed * math.sin(alpha) * math.cos(beta)
    return np.array([get("altitude", 1000.0), u, -v_frd, -w_frd, get("roll", 0.0), pitch, get("heading", 0.0),
                     get("p", 0.0), -get("q", 0.0), -get("r", 0.0)])


# ----------------------------------------------------------------------------- problem


@dataclasses.dataclass(frozen=True)
class _Config:
    """Static (hashable) description of a problem: part of the jit cache key."""

    kinds: tuple  # ((kind, start, stop), ...)
    channels: tuple
    segment_length: int
    substeps: int
    integrator: str
    ballast: int
    n_params: int
    jacobian: str = "forward"

    @property
    def needs_force(self) -> bool:
        """The accelerometer channels are fitted (they read the loads)."""
        return bool({"ax", "ay", "az"} & set(self.channels))


def _segments(records: Sequence[FlightRecord], channels: tuple, seg_len: int, defaults: Mapping):
    ctrl, meas, weight, dt, nxt, cmask, zref, where = [], [], [], [], [], [], [], []
    for ri, rec in enumerate(records):
        n = rec.num_samples
        n_seg = max(1, math.ceil(n / seg_len))
        u = rec.controls_array()
        y = np.stack([rec.outputs.get(c, np.zeros(n)) for c in channels], -1)
        w = np.array([1.0 / rec.noise[c] if c in rec.outputs else 0.0 for c in channels])
        base = len(ctrl)
        for j in range(n_seg):
            idx = j * seg_len + np.arange(seg_len)
            valid = idx < n
            idc = np.minimum(idx, n - 1)
            ctrl.append(u[idc])
            meas.append(y[idc])
            weight.append(w[None, :] * valid[:, None])
            dt.append(rec.dt)
            last = j == n_seg - 1
            nxt.append(base + j if last else base + j + 1)
            cmask.append(0.0 if last else 1.0)
            zref.append(_guess_z(rec, j * seg_len, defaults))
            where.append((ri, j * seg_len, int(valid.sum())))
    data = dict(controls=np.stack(ctrl), meas=np.stack(meas), weight=np.stack(weight), dt=np.array(dt),
                next=np.array(nxt, np.int32), cont_mask=np.array(cmask), zref=np.stack(zref))
    return data, where


def _segment_predict(x_ac, zn, seg, nominal, atmosphere, pdata, cfg: _Config):
    """Predicted outputs (L, C) and end state z (10,) of one segment.

    x_ac: (P,) normalised aircraft parameters; zn: (10,) normalised initial state.
    """
    values = {}
    for kind, a, b in cfg.kinds:
        values[kind] = pdata["nominal"][a:b] + pdata["scale"][a:b] * x_ac[a:b]
    ac = _apply_params(nominal, values, pdata["basis"], cfg.ballast)
    z0 = seg["zref"] + pdata["state_scale"] * zn
    s0 = state_from_z(z0)
    L, k = cfg.segment_length, cfg.substeps
    u = seg["controls"]
    sched = Controls(*(jnp.repeat(u[:, i], k) for i in range(len(CONTROL_CHANNELS))))
    flight = Flight(aircraft=ac, controller=ScheduledControls(sched), atmosphere=atmosphere, dt=seg["dt"] / k,
                    integrator=cfg.integrator, loads_kernel="vectorised")
    # The accelerometers read the force of each sample's first step (its loads at the sample's
    # state and controls), kept from the rollout rather than computed a second time.
    _, traj, force = fly(flight, start(flight, s0), L * k, record_every=k,
                         record=lambda c: unflatten_state(c.y, c.status),
                         keep=lambda c, out: out.diagnostics.force_body if cfg.needs_force else None)
    pts = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a[None], b[: L - 1]]), s0, traj)
    ctl = Controls(*(u[:, i] for i in range(len(CONTROL_CHANNELS))))
    force = None if force is None else tuple(f[:, 0] for f in force)  # (L,) each: sample j's first step
    pred = jax.vmap(lambda s, c, f: measure(ac, s.replace(status=None), c, cfg.channels, atmosphere=atmosphere,
                                            force_body=f))(pts, ctl, force)
    end = jax.tree_util.tree_map(lambda a: a[L - 1], traj)
    return pred, z_from_state(end)


def _wrap(d, mask):
    return jnp.where(mask, jnp.arctan2(jnp.sin(d), jnp.cos(d)), d)


def _solve(a, g, lam, free_mask):
    """LM step: (A + lam * diag(A)) dx = -g over the free variables (others held: dx = 0)."""
    d = jnp.maximum(jnp.diagonal(a), 1e-9 * jnp.max(jnp.diagonal(a)) + 1e-12)
    m = free_mask.astype(a.dtype)
    a_red = (a + lam * jnp.diag(d)) * m[:, None] * m[None, :] + jnp.diag(1.0 - m)
    return -jnp.linalg.solve(a_red, g * m)


#: active-set passes of the box-constrained LM step (each holds the variables a step pushes out of the box)
_ACTIVE_SET_PASSES = 5


@lazy_jit
def _lm_trial(a, g, lam, x, lo, hi):
    """One trial point of a box-constrained LM step: clip(x + dx, lo, hi) and dx.

    Variables at a bound that the step would push outward are held (active set)
    and the step is re-solved for the rest, up to ``_ACTIVE_SET_PASSES`` times;
    once no variable is pushed out the passes repeat the same solve. One compiled
    program for the whole step (eager small operations each cost a compile).
    """
    def one_pass(free, _):
        dx = _solve(a, g, lam, free)
        push = ((x <= lo) & (dx < 0)) | ((x >= hi) & (dx > 0))
        return free & ~push, dx

    _, dxs = jax.lax.scan(one_pass, jnp.ones_like(x, dtype=bool), None, length=_ACTIVE_SET_PASSES)
    dx = dxs[-1]
    return jnp.clip(x + dx, lo, hi), dx


def _normal_equations_impl(x, data, pdata, nominal, atmosphere, cont_scale, freeze_ac, cfg: _Config):
    """Cost, gradient J^T r, normal matrix J^T J and predictions at x (all normalised).

    x: (P + 10 S,) aircraft parameters then segment states. cont_scale multiplies
    continuity_sigma (relaxed continuity for the Adam phase).
    """
    P = cfg.n_params
    S = data["dt"].shape[0]
    x_ac = x[:P]
    zn = x[P:].reshape(S, 10)
    seg = {k: data[k] for k in ("controls", "zref", "dt")}

    def f(xa, z, s):
        return _segment_predict(xa, z, s, nominal, atmosphere, pdata, cfg)

    if cfg.jacobian == "forward":
        def with_jac(xa, z, s):
            return f(xa, z, s), jax.jacfwd(f, argnums=(0, 1))(xa, z, s)

        (pred, zend), ((jp_a, jp_z), (je_a, je_z)) = jax.vmap(with_jac, in_axes=(None, 0, 0))(x_ac, zn, seg)
    else:
        # central differences of the batched simulator, step FD_STEP in normalised units: the
        # S segments times (1 + 2 n) perturbations flown as one batch (one vmap: half the
        # tracing of a vmap inside a vmap)
        n = P + 10
        steps = jnp.concatenate([jnp.zeros((1, n)), FD_STEP * jnp.eye(n), -FD_STEP * jnp.eye(n)])
        lanes = steps.shape[0]
        xa_l = jnp.broadcast_to(x_ac + steps[:, :P], (S, lanes, P)).reshape(S * lanes, P)
        z_l = (zn[:, None, :] + steps[None, :, P:]).reshape(S * lanes, 10)
        seg_l = jax.tree_util.tree_map(lambda a: jnp.repeat(a, lanes, axis=0), seg)
        outs = jax.vmap(f)(xa_l, z_l, seg_l)
        outs = jax.tree_util.tree_map(lambda o: o.reshape((S, lanes) + o.shape[1:]), outs)

        def split(o):
            j = (o[:, 1:n + 1] - o[:, n + 1:]) / (2.0 * FD_STEP)  # (S, n, ...)
            j = jnp.moveaxis(j, 1, -1)
            return o[:, 0], j[..., :P], j[..., P:]

        (pred, jp_a, jp_z), (zend, je_a, je_z) = split(outs[0]), split(outs[1])
    ang = jnp.asarray([c in ANGLE_CHANNELS for c in cfg.channels])
    w = data["weight"]  # (S, L, C)
    r_m = _wrap(pred - data["meas"], ang) * w
    jm_a = jp_a * w[..., None]  # (S, L, C, P)
    jm_z = jp_z * w[..., None]  # (S, L, C, 10)
    # continuity
    cs = pdata["cont_sigma"] * cont_scale
    zabs_next = data["zref"][data["next"]] + pdata["state_scale"] * zn[data["next"]]
    cw = data["cont_mask"][:, None] / cs  # (S, 10)
    r_c = _wrap(zend - zabs_next, jnp.asarray(_ANGLE_STATE)) * cw
    jc_a = je_a * cw[..., None]
    jc_z = je_z * cw[..., None]
    jc_n = -(pdata["state_scale"] * cw)  # diagonal (S, 10) w.r.t. the next segment's zn
    # local blocks: variables [x_ac (P), zn_j (10), zn_next (10)]
    L, C = cfg.segment_length, len(cfg.channels)
    jm = jnp.concatenate([jm_a.reshape(S, L * C, P), jm_z.reshape(S, L * C, 10), jnp.zeros((S, L * C, 10))], -1)
    jc = jnp.concatenate([jc_a, jc_z, jax.vmap(jnp.diag)(jc_n)], -1)
    jl = jnp.concatenate([jm, jc], 1)  # (S, rows, P + 20)
    rl = jnp.concatenate([r_m.reshape(S, L * C), r_c], 1)
    a_loc = jnp.einsum("sri,srj->sij", jl, jl)
    g_loc = jnp.einsum("sri,sr->si", jl, rl)
    n = P + 10 * S
    idx = jnp.concatenate([jnp.broadcast_to(jnp.arange(P), (S, P)),
                           P + 10 * jnp.arange(S)[:, None] + jnp.arange(10),
                           P + 10 * data["next"][:, None] + jnp.arange(10)], 1)  # (S, P + 20)
    a = jnp.zeros((n, n), x.dtype).at[idx[:, :, None], idx[:, None, :]].add(a_loc)
    g = jnp.zeros(n, x.dtype).at[idx].add(g_loc)
    # priors
    pw = jnp.concatenate([pdata["prior_w"], jnp.broadcast_to(pdata["state_prior_w"], (S, 10)).reshape(-1)])
    r_p = pw * x
    a = a + jnp.diag(pw * pw)
    g = g + pw * r_p
    cost_meas = jnp.sum(r_m * r_m)
    cost = cost_meas + jnp.sum(r_c * r_c) + jnp.sum(r_p * r_p)
    # optionally freeze the aircraft parameters (states-only phase)
    keep = jnp.concatenate([jnp.where(freeze_ac, 0.0, 1.0) * jnp.ones(P), jnp.ones(10 * S)])
    a = a * keep[:, None] * keep[None, :] + jnp.diag(1.0 - keep)
    g = g * keep
    per_channel = jnp.sum(r_m * r_m, axis=(0, 1))
    return dict(cost=cost, cost_meas=cost_meas, cost_cont=jnp.sum(r_c * r_c), g=g, a=a, pred=pred,
                per_channel=per_channel)


_normal_equations = lazy_jit(_normal_equations_impl, static_argnames=("cfg",))


# ----------------------------------------------------------------------------- result


@dataclasses.dataclass
class FitResult:
    """Outcome of ``fit``.

    Attributes:
      aircraft: the fitted ``Aircraft``.
      params: label -> fitted value (natural units; see the module doc).
      nominal: label -> starting (prior mean) value.
      std: label -> 1-sigma uncertainty (Gauss-Newton, marginal).
      covariance: (P, P) covariance of the aircraft parameters, ``labels`` order.
      labels: parameter labels, e.g. "cl_scale[aileron]", "mass", "cg_x".
      loss_history: cost (sum of squared weighted residuals, priors and continuity included) per iteration.
      phase_history: phase name ("states", "adam", "lm", "lbfgs") of each loss_history entry.
      chi2: measurement part of the final cost; dof: measured samples - free variables.
      chi2_per_channel: channel -> its share of chi2.
      rms_residual: channel -> RMS of (simulated - measured) [channel unit], all records.
      predictions: per record, channel -> (T,) simulated output at the fit.
      records: the (validated) records fitted.
      segment_states: (S, 10) fitted segment initial states z (natural units).
      converged: the final phase met its tolerance.
      seconds: wall time of the fit (compilation included).
      message: a short status line.
    """

    aircraft: Aircraft
    params: dict
    nominal: dict
    std: dict
    covariance: np.ndarray
    labels: tuple
    loss_history: list
    phase_history: list
    chi2: float
    dof: int
    chi2_per_channel: dict
    rms_residual: dict
    predictions: list
    records: list
    segment_states: np.ndarray
    converged: bool
    seconds: float
    message: str = ""

    def summary(self) -> str:
        """A table of parameters: nominal, fitted, 1-sigma, change."""
        lines = [f"{'parameter':34s} {'nominal':>12s} {'fitted':>12s} {'1-sigma':>10s} {'change':>8s}"]
        for k in self.labels:
            nom, val, sd = self.nominal[k], self.params[k], self.std[k]
            rel = f"{(val - nom) / abs(nom) * 100:7.2f}%" if abs(nom) > 1e-9 else f"{'-':>8s}"
            lines.append(f"{k:34s} {nom:12.6g} {val:12.6g} {sd:10.3g} {rel}")
        lines.append(f"chi2 = {self.chi2:.1f} for {self.dof} dof (reduced {self.chi2 / max(self.dof, 1):.3f}); "
                     f"{self.message}")
        return "\n".join(lines)


# ----------------------------------------------------------------------------- fit


def fit(aircraft: Aircraft, records: FlightRecord | Sequence[FlightRecord], free="tables", *, groups="auto",
        priors: Mapping | None = None, bounds: Mapping | None = None, segment_length: int = 40, substeps: int = 2,
        integrator: str = "euler", adam_steps: int = 100, adam_lr: float = 0.01, finisher: str = "lm",
        finish_steps: int = 30, state_steps: int = 3, tol: float = 1e-9, continuity_sigma=None,
        adam_continuity_factor: float = 100.0, covariance_scale: str = "noise", table_states=("neutral",),
        atmosphere=None, state_defaults: Mapping | None = None, jacobian: str = "central",
        progress: bool | None = None) -> FitResult:
    """Fit the ``free`` parameters of ``aircraft`` to flight ``records``.

    Args:
      aircraft: the nominal ``Aircraft`` (starting point and prior mean).
      records: ``FlightRecord``(s) (``jaxflight.identification.records.load_records``).
      free: parameter kinds (comma string or sequence; see the module doc).
      groups: element groups for per-group kinds ("auto", "element" or a mapping).
      priors: kind -> prior sigma (natural units; scalar or per component;
        ``math.inf`` for none). Defaults: ``DEFAULT_PRIOR`` (weak).
      bounds: kind -> (lower, upper) natural units (default ``DEFAULT_BOUNDS``).
      segment_length: samples per shooting segment (static).
      substeps: simulator steps per sample interval; integrator: "euler"
        (default), "semi_implicit" or "rk4" (the synthetic case of
        tests/test_fit.py: Euler 5.2 s cold / 2.1 s warm, RK4 11 s / 7 s;
        the rollouts use the element-vectorised loads kernel, which compiles
        in a third of the unrolled kernel's time: docs/gradients.md).
      adam_steps, adam_lr: first phase (optax.adam on normalised variables).
      finisher: "lm" (Levenberg-Marquardt), "lbfgs" (optax.lbfgs) or "none";
        finish_steps: its iteration limit; tol: relative cost decrease to stop.
      state_steps: Gauss-Newton steps on the segment states alone, first.
      continuity_sigma: (10,) per state component (natural units), default
        ``CONTINUITY_SIGMA``; adam_continuity_factor relaxes it during Adam.
      covariance_scale: "noise" (trust the stated noise) or "residual" (times reduced chi^2).
      table_states: flap states freed by cl_table/cd_table ("neutral", "down", "up").
      atmosphere: default ``ISA()``; state_defaults: guesses for unmeasured
        channels at segment starts (e.g. {"altitude": 500.0}).
      jacobian: "central" (default: central differences of the batched, compiled
        simulator, step ``FD_STEP`` in normalised units) or "forward"
        (``jax.jacfwd`` through the rollout: exact; on the synthetic case
        10.5 s cold / 1.5 s warm against central differences' 5.2 s / 2.1 s, so
        faster once compiled; benchmarks/fit_throughput.py checks that the two
        agree).
      progress: tqdm progress bar (default: on when the fit has > 50 iterations).
    Returns:
      a ``FitResult``.
    """
    t_start = _time.perf_counter()
    if isinstance(records, FlightRecord):
        records = [records]
    records = [validate_record(r) for r in records]
    if not records:
        raise FitError("no records to fit")
    if finisher not in ("lm", "lbfgs", "none"):
        raise FitError(f"finisher={finisher!r}: use 'lm', 'lbfgs' or 'none'")
    if jacobian not in ("central", "forward"):
        raise FitError(f"jacobian={jacobian!r}: use 'central' or 'forward'")
    if covariance_scale not in ("noise", "residual"):
        raise FitError(f"covariance_scale={covariance_scale!r}: use 'noise' or 'residual'")
    seg_len = int(segment_length)
    if seg_len < 2:
        raise FitError(f"segment_length must be >= 2 samples, got {segment_length}")
    out_dtype = jnp.result_type(float)
    with jax.enable_x64(True):
        ac64 = jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float64), aircraft)
        free_kinds = _parse_free(free)
        blocks = _make_blocks(ac64, free_kinds, groups, dict(priors or {}), dict(bounds or {}), tuple(table_states))
        ballast = _ballast_index(ac64) if {"cg", "inertia"} & set(free_kinds) else 0
        kinds, start = [], 0
        for b in blocks:
            kinds.append((b.kind, start, start + len(b.labels)))
            start += len(b.labels)
        P = start
        channels = tuple(c for c in OUTPUT_CHANNELS if any(c in r.outputs for r in records))
        cfg = _Config(tuple(kinds), channels, seg_len, int(substeps), integrator, ballast, P, jacobian)
        data_np, where = _segments(records, channels, seg_len, dict(state_defaults or {}))
        S = data_np["dt"].shape[0]
        cont = np.asarray(CONTINUITY_SIGMA if continuity_sigma is None else continuity_sigma, float)
        cat = lambda f: np.concatenate([getattr(b, f) for b in blocks])  # noqa: E731
        nominal_v, scale_v, prior_v = cat("nominal"), cat("scale"), cat("prior_sigma")
        pdata = dict(nominal=jnp.asarray(nominal_v), scale=jnp.asarray(scale_v),
                     prior_w=jnp.asarray(np.where(np.isfinite(prior_v), scale_v / prior_v, 0.0)),
                     basis={b.kind: jnp.asarray(b.basis) for b in blocks if b.basis is not None},
                     state_scale=jnp.asarray(STATE_SCALE), cont_sigma=jnp.asarray(cont),
                     state_prior_w=jnp.asarray(STATE_SCALE / STATE_PRIOR_SIGMA))
        data = {k: jnp.asarray(v) for k, v in data_np.items()}
        atmosphere = ISA() if atmosphere is None else atmosphere
        lo = np.concatenate([(cat("lower") - nominal_v) / scale_v, np.full(10 * S, -np.inf)])
        hi = np.concatenate([(cat("upper") - nominal_v) / scale_v, np.full(10 * S, np.inf)])
        lo_j, hi_j = jnp.asarray(lo), jnp.asarray(hi)
        x = jnp.zeros(P + 10 * S)

        def evaluate(x, cont_scale=1.0, freeze=False):
            return _normal_equations(x, data, pdata, ac64, atmosphere, jnp.asarray(cont_scale, jnp.float64),
                                     jnp.asarray(freeze), cfg=cfg)

        history, phases = [], []
        total_iters = state_steps + adam_steps + finish_steps
        bar = _progress(total_iters, progress)
        converged = False
        try:
            # phase 1: segment states only (Gauss-Newton with damping)
            x, _ = _lm(evaluate, x, lo_j, hi_j, state_steps, tol, history, phases, "states", bar, freeze=True)
            # phase 2: Adam, relaxed continuity
            if adam_steps > 0:
                x = _adam(evaluate, x, lo_j, hi_j, adam_steps, adam_lr, adam_continuity_factor, history, phases, bar)
            # phase 3: finisher
            if finisher == "lm":
                x, converged = _lm(evaluate, x, lo_j, hi_j, finish_steps, tol, history, phases, "lm", bar)
            elif finisher == "lbfgs":
                x, converged = _lbfgs(evaluate, x, lo_j, hi_j, finish_steps, tol, history, phases, bar)
        finally:
            if bar is not None:
                bar.close()
        final = evaluate(x)
        a = np.asarray(final["a"])
        try:
            cov_full = np.linalg.inv(a)
        except np.linalg.LinAlgError:
            cov_full = np.linalg.pinv(a)
        n_meas = int(np.count_nonzero(data_np["weight"]))
        dof = max(n_meas - (P + 10 * S), 1)
        chi2 = float(final["cost_meas"])
        cov = cov_full[:P, :P] * np.outer(scale_v, scale_v)
        if covariance_scale == "residual":
            cov = cov * (chi2 / dof)
        x_np = np.asarray(x)
        values_v = nominal_v + scale_v * x_np[:P]
        values = {k: jnp.asarray(values_v[a_:b_]) for k, a_, b_ in kinds}
        fitted = _apply_params(ac64, values, pdata["basis"], ballast)
        labels = tuple(lbl for b in blocks for lbl in b.labels)
        pred = np.asarray(final["pred"])
        predictions = [dict() for _ in records]
        sq = {c: 0.0 for c in channels}
        cnt = {c: 0 for c in channels}
        for s_i, (ri, k0, nvalid) in enumerate(where):
            for ci, c in enumerate(channels):
                if c not in records[ri].outputs:
                    continue
                arr = predictions[ri].setdefault(c, np.full(records[ri].num_samples, np.nan))
                arr[k0:k0 + nvalid] = pred[s_i, :nvalid, ci]
        for ri, rec in enumerate(records):
            for c in rec.outputs:
                d = predictions[ri][c] - rec.outputs[c]
                if c in ANGLE_CHANNELS:
                    d = np.arctan2(np.sin(d), np.cos(d))
                sq[c] += float(np.sum(d * d))
                cnt[c] += d.size
        zfit = np.asarray(data_np["zref"] + STATE_SCALE * x_np[P:].reshape(S, 10))
    fitted_out = jax.tree_util.tree_map(lambda v: jnp.asarray(v, out_dtype), fitted)
    std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    msg = (f"{'converged' if converged else 'stopped'} after {len(history)} iterations; "
           f"continuity cost {float(final['cost_cont']):.3g}")
    return FitResult(
        aircraft=fitted_out,
        params=dict(zip(labels, map(float, values_v))),
        nominal=dict(zip(labels, map(float, nominal_v))),
        std=dict(zip(labels, map(float, std))),
        covariance=cov,
        labels=labels,
        loss_history=[float(h) for h in history],
        phase_history=phases,
        chi2=chi2,
        dof=dof,
        chi2_per_channel={c: float(v) for c, v in zip(channels, np.asarray(final["per_channel"]))},
        rms_residual={c: math.sqrt(sq[c] / cnt[c]) for c in channels if cnt[c]},
        predictions=predictions,
        records=records,
        segment_states=zfit,
        converged=bool(converged),
        seconds=_time.perf_counter() - t_start,
        message=msg,
    )


def _progress(total, progress):
    if progress is None:
        progress = total > 50
    if not progress:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover
        return None
    return tqdm(total=total, desc="fit", unit="it")


def _tick(bar, cost, phase):
    if bar is not None:
        bar.update(1)
        bar.set_postfix(phase=phase, cost=f"{cost:.4g}")


def _lm(evaluate, x, lo, hi, steps, tol, history, phases, name, bar, freeze=False):
    """Levenberg-Marquardt with box projection; returns (x, converged)."""
    if steps <= 0:
        return x, False
    ev = evaluate(x, freeze=freeze)
    cost = float(ev["cost"])
    lam = 1e-3
    converged = False
    for _ in range(steps):
        accepted = False
        for _ in range(10):
            x_new, dx = _lm_trial(ev["a"], ev["g"], lam, x, lo, hi)
            ev_new = evaluate(x_new, freeze=freeze)
            cost_new = float(ev_new["cost"])
            if np.isfinite(cost_new) and cost_new < cost:
                accepted = True
                break
            lam *= 8.0
        if not accepted:
            converged = True  # no descent direction left at this damping: at a minimum (to rounding)
            history.append(cost)
            phases.append(name)
            _tick(bar, cost, name)
            break
        rel = (cost - cost_new) / max(cost, 1e-300)
        if _DEBUG:
            pred_red = -float(jnp.vdot(ev["g"], dx)) * 2 - float(jnp.vdot(dx, ev["a"] @ dx))
            print(f"  lm {name} lam={lam:.2e} cost {cost:.6g} -> {cost_new:.6g} predicted {cost - pred_red:.6g} "
                  f"|dx|={float(jnp.max(jnp.abs(dx))):.3g}")
        x, ev, cost = x_new, ev_new, cost_new
        lam = max(lam / 4.0, 1e-9)
        history.append(cost)
        phases.append(name)
        _tick(bar, cost, name)
        if rel < tol:
            converged = True
            break
    return x, converged


@lazy_jit
def _adam_init(x):
    import optax

    return optax.adam(1.0).init(x)  # Adam's moments do not depend on the learning rate


@lazy_jit
def _adam_update(g, state, x, lo, hi, lr):
    """One projected Adam step on the cost, whose gradient is 2 g (g = J^T r)."""
    import optax

    updates, state = optax.adam(lr).update(2.0 * g, state, x)
    return jnp.clip(optax.apply_updates(x, updates), lo, hi), state


@lazy_jit
def _lbfgs_direction(g, state, x):
    """L-BFGS direction for the cost's gradient 2 g, its slope, and the new memory.

    A direction that is not a descent direction is replaced by the gradient (memory reset).
    """
    import optax

    opt = optax.scale_by_lbfgs()
    grad = 2.0 * g
    direction, new_state = opt.update(grad, state, x)
    slope = jnp.vdot(grad, direction)
    descent = slope > 0
    reset = opt.init(x)
    direction = jnp.where(descent, direction, grad)
    new_state = jax.tree_util.tree_map(lambda a, b: jnp.where(descent, a, b), new_state, reset)
    return direction, jnp.where(descent, slope, jnp.vdot(grad, grad)), new_state


@lazy_jit
def _lbfgs_init(x):
    import optax

    return optax.scale_by_lbfgs().init(x)


@lazy_jit
def _line_point(x, direction, t, lo, hi):
    return jnp.clip(x - t * direction, lo, hi)


def _adam(evaluate, x, lo, hi, steps, lr, cont_factor, history, phases, bar):
    state = _adam_init(x)
    best_x, best = x, np.inf
    for _ in range(steps):
        ev = evaluate(x, cont_scale=cont_factor)
        cost = float(ev["cost"])
        if not np.isfinite(cost):
            x = best_x
            break
        if cost < best:
            best, best_x = cost, x
        x, state = _adam_update(ev["g"], state, x, lo, hi, lr)
        history.append(cost)
        phases.append("adam")
        _tick(bar, cost, "adam")
    return best_x


def _lbfgs(evaluate, x, lo, hi, steps, tol, history, phases, bar):
    """L-BFGS (optax.scale_by_lbfgs directions, as in ``optax.lbfgs``) with a host-side
    backtracking Armijo line search on the already compiled cost; returns (x, converged).

    (``optax.lbfgs``'s own zoom line search would trace the whole cost into a
    ``lax.while_loop`` and compile it a second time.)
    """
    state = _lbfgs_init(x)
    ev = evaluate(x)
    cost, g = float(ev["cost"]), ev["g"]
    converged = False
    for _ in range(steps):
        direction, slope, state = _lbfgs_direction(g, state, x)
        slope = float(slope)
        t, accepted = 1.0, False
        for _ in range(20):
            x_new = _line_point(x, direction, t, lo, hi)
            ev_new = evaluate(x_new)
            cost_new = float(ev_new["cost"])
            if np.isfinite(cost_new) and cost_new <= cost - 1e-4 * t * slope:
                accepted = True
                break
            t *= 0.5
        if not accepted:
            converged = True
            break
        rel = (cost - cost_new) / max(cost, 1e-300)
        x, cost, g = x_new, cost_new, ev_new["g"]
        history.append(cost)
        phases.append("lbfgs")
        _tick(bar, cost, "lbfgs")
        if rel < tol:
            converged = True
            break
    return x, converged
