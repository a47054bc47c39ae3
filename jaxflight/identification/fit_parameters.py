"""The fit's parameterisation: free-parameter kinds, element groups, blocks, and applying values.

A *block* (``ParameterBlock``) is one free kind (``cl_scale``, ``mass``, ...) with its labels,
nominal values, normalisation scale, prior sigma, bounds and, for per-group kinds, the basis
matrix that maps its values onto the aircraft's arrays. ``apply_values`` applies natural-unit
values to an aircraft (traceable: the fitted aircraft); ``flown_model`` says the same values as a
``Dispersion`` over the nominal aircraft (what the fit flies); ``apply_parameters`` does it by label. See
``jaxflight.identification.fitting`` for the table of kinds.
"""

from __future__ import annotations

import dataclasses
import math
import re
from typing import Mapping

import jax.numpy as jnp
import numpy as np

from jaxflight.core.aircraft import CONTROL_AXES, Aircraft, mass_properties
from jaxflight.core.dispersion import Dispersion

FREE_KINDS = ("cl_scale", "cd_scale", "cl_offset", "cd_offset", "cl_table", "cd_table", "incidence",
              "control_gain", "thrust", "mass", "cg", "inertia")
ALIASES = {"tables": ("cl_scale", "cd_scale")}
#: order of application (tables, geometry, propulsion, then mass properties).
_ORDER = FREE_KINDS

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


@dataclasses.dataclass(frozen=True)
class ParameterBlock:
    """One free kind: its labels, nominal values, scale, prior sigma, bounds (natural units) and basis."""

    kind: str
    labels: tuple
    nominal: np.ndarray
    scale: np.ndarray
    prior_sigma: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    basis: np.ndarray | None = None  # kind-specific matrix (see apply_values)


def parse_free(free) -> tuple:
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


def ballast_index(ac: Aircraft) -> int:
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


def make_blocks(ac: Aircraft, free: tuple, groups, priors: Mapping, bounds: Mapping, table_states) -> list:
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
            # basis: (1, 1), the factor from the value to Dispersion.thrust_scale (see flown_model)
            if float(ac.max_thrust) > 0.0:  # the seed's constant-thrust engine: its full-throttle thrust [N]
                labels, nominal = ["max_thrust"], np.array([float(ac.max_thrust)])
                has_propeller = float(ac.static_thrust) > 0.0 and float(ac.power) > 0.0
                basis = None if has_propeller else np.array([[1.0 / float(ac.max_thrust)]])
            else:  # a propeller: one factor on its power and static thrust (thrust x factor at every speed)
                labels, nominal, basis = ["thrust_scale"], np.array([1.0]), np.array([[1.0]])
        elif kind == "mass":
            labels, nominal = ["mass"], np.array([float(ac.mass)])
        elif kind == "cg":
            ballast_index(ac)
            labels, nominal = ["cg_x", "cg_y", "cg_z"], np.asarray(ac.cg, float).copy()
        elif kind == "inertia":
            ballast_index(ac)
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
        blocks.append(ParameterBlock(kind, tuple(labels), nominal.astype(float), scale.astype(float),
                             prior_sigma.astype(float), lo, hi, basis))
    return blocks


def apply_values(ac: Aircraft, values: dict, basis: dict, ballast: int) -> Aircraft:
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


def flown_model(ac: Aircraft, values: dict, basis: dict, ballast: int) -> tuple[Aircraft, Dispersion]:
    """(aircraft, dispersion) that fly as ``apply_values(ac, values, basis, ballast)`` (traceable).

    What the fit flies per evaluation: the nominal aircraft, unchanged, and a
    ``Dispersion`` of the free values, so the tables and geometry stay shared
    by every segment and perturbation (``jaxflight.core.dispersion``):

    * cl/cd scales and offsets per group: ``cl_scale`` ... (E,) through the group basis;
    * incidence: ``incidence_offset``; control_gain: ``control_gain`` (4,);
    * thrust: ``thrust_scale`` (the propeller's factor, or max_thrust / nominal);
    * mass, cg, inertia: ``mass_scale``, ``cg_offset`` and, when the ballast
      element moves or changes, ``inertia_offset`` (the tensor of the moved
      elements about the new CG, minus the scaled nominal one) and ``arm_offset``
      (the ballast's point of action moves with its mass, as in ``apply_values``).

    Two kinds are baked into the returned aircraft instead, because a Dispersion
    cannot say them: ``cl_table`` / ``cd_table`` (a per-breakpoint change is a new
    table, not a scale or offset of one; divided by the element's C scale so that
    scale * (table + delta / scale) + offset = scale * table + offset + delta, the
    order of ``apply_values``), and ``thrust`` of an aircraft with both engines
    (``max_thrust`` alone changes, which no factor on the summed thrust says).
    """
    fields, tables = {}, ac.tables
    per_group = lambda kind, neutral: neutral + (values[kind] - neutral) @ basis[kind]
    for kind in ("cl_scale", "cd_scale"):
        if kind in values:
            fields[kind] = per_group(kind, 1.0)
    for kind in ("cl_offset", "cd_offset"):
        if kind in values:
            fields[kind] = per_group(kind, 0.0)
    for kind, name in (("cl_table", "cl"), ("cd_table", "cd")):
        if kind in values:
            delta = (values[kind] @ basis[kind]).reshape(getattr(tables, name).shape)
            if f"{name}_scale" in fields:
                delta = delta / fields[f"{name}_scale"][:, None, None]
            tables = tables.replace(**{name: getattr(tables, name) + delta})
    if tables is not ac.tables:
        ac = ac.replace(tables=tables)
    if "incidence" in values:
        fields["incidence_offset"] = values["incidence"] @ basis["incidence"]
    if "control_gain" in values:
        fields["control_gain"] = per_group("control_gain", 1.0)
    if "thrust" in values:
        if "thrust" in basis:  # one engine: a factor on the thrust (max_thrust / nominal, or the propeller's)
            fields["thrust_scale"] = (values["thrust"] @ basis["thrust"])[0]
        else:  # both engines: max_thrust alone
            ac = ac.replace(max_thrust=values["thrust"][0])
    if {"mass", "cg", "inertia"} & set(values):
        fields.update(_mass_fields(ac, values, ballast))
    return ac, Dispersion(**fields)


def _mass_fields(ac: Aircraft, values: dict, ballast: int) -> dict:
    """The Dispersion fields of free mass, cg and inertia values (``apply_values``' element changes, summed up)."""
    m, pos, loc = ac.element_mass, ac.element_position, ac.element_inertia
    fields = {}
    if "mass" in values:
        s = values["mass"][0] / jnp.sum(m)
        m, loc = m * s, loc * s
        fields["mass_scale"] = s
    if "cg" in values:
        total = jnp.sum(m)
        cg_now = jnp.sum(m[:, None] * pos, axis=0) / total
        shift = (values["cg"] - cg_now) * total / m[ballast]
        pos = pos.at[ballast].add(shift)
        fields["cg_offset"] = values["cg"] - ac.cg
        fields["arm_offset"] = jnp.zeros_like(ac.r).at[ballast].set(shift)
    if {"cg", "inertia"} & set(values):
        _, _, _, inertia = mass_properties(m, pos, loc)
        if "inertia" in values:
            inertia = inertia + jnp.diag(values["inertia"] - jnp.diagonal(inertia))
        fields["inertia_offset"] = inertia - fields.get("mass_scale", 1.0) * ac.inertia
    return fields


_LABEL_KIND = {"max_thrust": "thrust", "thrust_scale": "thrust", "mass": "mass", "cg_x": "cg", "cg_y": "cg",
               "cg_z": "cg", "Ixx": "inertia", "Iyy": "inertia", "Izz": "inertia"}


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
    kinds = parse_free(sorted({_kind_of(k) for k in params}, key=FREE_KINDS.index))
    blocks = make_blocks(aircraft, kinds, groups, {}, {}, tuple(table_states))
    known = {lbl for b in blocks for lbl in b.labels}
    for k in params:
        if k not in known:
            raise FitError(f"parameter {k!r} does not exist with these groups; available: {', '.join(sorted(known))}")
    values = {}
    for b in blocks:
        values[b.kind] = jnp.asarray([float(params.get(lbl, nom)) for lbl, nom in zip(b.labels, b.nominal)],
                                     jnp.asarray(aircraft.mass).dtype)
    ballast = ballast_index(aircraft) if {"cg", "inertia"} & set(kinds) else 0
    basis = {b.kind: jnp.asarray(b.basis, jnp.asarray(aircraft.mass).dtype) for b in blocks if b.basis is not None}
    return apply_values(aircraft, values, basis, ballast)


__all__ = ["ALIASES", "DEFAULT_BOUNDS", "DEFAULT_PRIOR", "FREE_KINDS", "FitError", "ParameterBlock", "apply_parameters",
           "apply_values", "ballast_index", "element_groups", "flown_model", "make_blocks", "parse_free"]
