"""Per-lane changes to a shared nominal aircraft, applied inside the step (dispersions as data).

A fleet of N dispersed aircraft is ONE nominal ``Aircraft`` (a compile-time
constant: its tables, geometry and mass properties fold into the step) plus
a small ``Dispersion`` pytree per lane. The element loads and the rigid-body
equations read the dispersion where each quantity enters, so batching costs
a few numbers per lane instead of a copy of every table:

* mass and inertia scale the totals (``mass``, ``inertia``, ``inertia_inv``);
* the CG offset moves every element's arm ``r_e`` (the seed's thrust line stays
  through the CG; a table propeller's arm moves with the elements');
* thrust scales the engine's output (a table propeller's thrust, not its torque);
* C_L and C_D scales and offsets apply to each element's table value right
  after the lookup, before the post-stall blend: for piecewise-linear tables
  this is exactly the lookup of the scaled table ``s * table + o``;
* the incidence offset adds to the element's control-driven rotation angle,
  which turns its normal and chord exactly as a changed ``incidence`` would.

``apply_dispersion`` bakes a dispersion into an ``Aircraft`` (the same
numbers, to rounding: ``tests/test_core.py`` checks it), for code that needs
a plain aircraft, such as a trim of one dispersed lane.

The same mechanism serves Monte Carlo (drawn per lane), domain randomisation
in the Brax environments, and parameter fitting (the fields are the free
variables). ``sample_dispersion(key, spec, aircraft)`` draws one lane's
``Dispersion`` from a host-side ``DispersionSpec`` of distributions; the Monte
Carlo lane and the environments' domain randomisation both call it, so a lane
with the same key flies the same aircraft in either.
"""

from __future__ import annotations

import dataclasses
import math
import zlib

import jax
import jax.numpy as jnp

from jaxflight.core.aircraft import Aircraft
from jaxflight.core.pytree import pytree_dataclass

#: Per-element fields of ``Dispersion`` (each (E,) when set).
ELEMENT_FIELDS = ("cl_scale", "cl_offset", "cd_scale", "cd_offset", "incidence_offset")
#: Whole-aircraft fields of ``Dispersion``.
AIRCRAFT_FIELDS = ("mass_scale", "inertia_scale", "cg_offset", "thrust_scale")


@pytree_dataclass
class Dispersion:
    """How one lane's aircraft differs from the nominal one. ``None`` fields are not dispersed.

    Attributes (shapes for one lane; E = number of elements):
      mass_scale: () total mass factor [-].
      inertia_scale: () factor on the inertia tensor beyond the mass scale
        (the tensor scales by ``mass_scale * inertia_scale``) [-].
      cg_offset: (3,) CG displacement, body frame (x forward, y port, z up) [m]
        (an array or a 3-tuple of () arrays / floats; the tuple keeps lanes' components apart).
      thrust_scale: () engine thrust factor [-].
      cl_scale, cl_offset: (E,) per-element lift coefficient: C_L = s C_L,table + o.
      cd_scale, cd_offset: (E,) per-element drag coefficient: C_D = s C_D,table + o.
      incidence_offset: (E,) per-element incidence change [rad] (rigging).
    """

    mass_scale: jnp.ndarray | None = None
    inertia_scale: jnp.ndarray | None = None
    cg_offset: jnp.ndarray | None = None
    thrust_scale: jnp.ndarray | None = None
    cl_scale: jnp.ndarray | None = None
    cl_offset: jnp.ndarray | None = None
    cd_scale: jnp.ndarray | None = None
    cd_offset: jnp.ndarray | None = None
    incidence_offset: jnp.ndarray | None = None

    def element(self, name: str, e: int):
        """Field ``name`` of element ``e`` (a () array), or None when not dispersed.

        A per-element field may also be a tuple of E entries, each a () array, a
        Python float or None; a Python float equal to the neutral value (1 for a
        scale, 0 for an offset) counts as not dispersed, so that lanes of a fleet
        whose dispersion touches only some elements cost nothing for the others.
        """
        return element_entry(getattr(self, name), name, e)


def element_entry(value, name: str, e: int):
    """Entry ``e`` of a per-element dispersion field ``value`` named ``name`` (see ``Dispersion.element``)."""
    if value is None:
        return None
    item = value[e] if isinstance(value, tuple) else value[..., e]
    if isinstance(item, (int, float)) and float(item) == (1.0 if name.endswith("_scale") else 0.0):
        return None
    return item


def validate_dispersion(dispersion: Dispersion | None, num_elements: int) -> None:
    """Raise ``ValueError`` (host side) when a concrete dispersion has the wrong shapes."""
    if dispersion is None:
        return
    for name in ELEMENT_FIELDS:
        value = getattr(dispersion, name)
        if isinstance(value, tuple):
            if len(value) != num_elements:
                raise ValueError(f"Dispersion.{name} must have one entry per element ({num_elements}), "
                                 f"got {len(value)}")
        elif value is not None and jnp.shape(value)[-1:] != (num_elements,):
            raise ValueError(f"Dispersion.{name} must have a last axis of one entry per element "
                             f"({num_elements}), got shape {jnp.shape(value)}")
    cg = dispersion.cg_offset
    if cg is not None and (len(cg) != 3 if isinstance(cg, tuple) else jnp.shape(cg)[-1:] != (3,)):
        raise ValueError(f"Dispersion.cg_offset must be (..., 3) [m], got shape {jnp.shape(dispersion.cg_offset)}")


def mass_and_inertia_scale(aircraft: Aircraft, dispersion: Dispersion | None):
    """(mass () [kg], inertia factor () or None): the lane's mass and the factor on its inertia tensor.

    The step multiplies vectors by the factor instead of building a (3, 3)
    tensor per lane (a per-lane matrix is read strided from memory every step).
    """
    if dispersion is None:
        return aircraft.mass, None
    mass, scale = aircraft.mass, None
    if dispersion.mass_scale is not None:
        mass = mass * dispersion.mass_scale
        scale = dispersion.mass_scale
    if dispersion.inertia_scale is not None:
        scale = dispersion.inertia_scale if scale is None else scale * dispersion.inertia_scale
    return mass, scale


def element_arm(aircraft: Aircraft, dispersion: Dispersion | None, e: int):
    """3-tuple: element ``e``'s position relative to the lane's CG, body frame [m]."""
    r = (aircraft.r[e, 0], aircraft.r[e, 1], aircraft.r[e, 2])
    if dispersion is None or dispersion.cg_offset is None:
        return r
    d = dispersion.cg_offset
    return tuple(r[i] - d[i] for i in range(3))


def dispersed_mass_properties(aircraft: Aircraft, dispersion: Dispersion | None):
    """(mass (), inertia (3, 3), inertia_inv (3, 3), r (E, 3)) of the lane's aircraft (for baking, not the step).

    Fields left ``None`` cost nothing: the nominal values are returned as they are.
    """
    mass, inertia, inertia_inv, r = aircraft.mass, aircraft.inertia, aircraft.inertia_inv, aircraft.r
    if dispersion is None:
        return mass, inertia, inertia_inv, r
    scale = None
    if dispersion.mass_scale is not None:
        mass = mass * dispersion.mass_scale
        scale = dispersion.mass_scale
    if dispersion.inertia_scale is not None:
        scale = dispersion.inertia_scale if scale is None else scale * dispersion.inertia_scale
    if scale is not None:
        inertia = inertia * scale
        inertia_inv = inertia_inv / scale
    if dispersion.cg_offset is not None:
        r = r - _as_vector(dispersion.cg_offset)[None, :]
    return mass, inertia, inertia_inv, r


def _as_vector(v):
    return jnp.stack([jnp.asarray(x) for x in v]) if isinstance(v, tuple) else jnp.asarray(v)


def apply_dispersion(aircraft: Aircraft, dispersion: Dispersion | None) -> Aircraft:
    """The aircraft with ``dispersion`` baked into its arrays (one lane; vmap for many).

    Tables are scaled (``s * table + o``), incidences offset, mass properties
    replaced; element masses are left as they are, so call this instead of
    ``with_mass_properties`` afterwards.
    """
    if dispersion is None:
        return aircraft
    mass, inertia, inertia_inv, r = dispersed_mass_properties(aircraft, dispersion)
    changes = {"mass": mass, "inertia": inertia, "inertia_inv": inertia_inv, "r": r}
    if dispersion.cg_offset is not None:
        changes["cg"] = aircraft.cg + _as_vector(dispersion.cg_offset)
    if dispersion.thrust_scale is not None:
        # both engines: the propeller's thrust scales with its power and static thrust together
        s = dispersion.thrust_scale
        changes.update(max_thrust=aircraft.max_thrust * s, power=aircraft.power * s,
                       static_thrust=aircraft.static_thrust * s)
        if aircraft.propeller is not None:
            # the table propeller: its thrust is linear in C_T, which the rpm does not depend on
            prop = aircraft.propeller
            changes["propeller"] = prop.replace(thrust_coefficient=prop.thrust_coefficient * s)
    tables = aircraft.tables
    neutral = lambda name: 1.0 if name.endswith("_scale") else 0.0
    as_array = lambda name, v: (jnp.stack([jnp.asarray(neutral(name) if x is None else x, jnp.result_type(float))
                                           for x in v]) if isinstance(v, tuple) else jnp.asarray(v))
    dispersion = dispersion.replace(**{n: as_array(n, getattr(dispersion, n)) for n in ELEMENT_FIELDS
                                       if getattr(dispersion, n) is not None})
    per_element = lambda v: jnp.asarray(v)[:, None, None]  # (E,) -> (E, 1, 1) over (E, 3, K) table rows
    if dispersion.cl_scale is not None:
        tables = tables.replace(cl=tables.cl * per_element(dispersion.cl_scale))
    if dispersion.cl_offset is not None:
        tables = tables.replace(cl=tables.cl + per_element(dispersion.cl_offset))
    if dispersion.cd_scale is not None:
        tables = tables.replace(cd=tables.cd * per_element(dispersion.cd_scale))
    if dispersion.cd_offset is not None:
        tables = tables.replace(cd=tables.cd + per_element(dispersion.cd_offset))
    changes["tables"] = tables
    if dispersion.incidence_offset is not None:
        changes["incidence"] = aircraft.incidence + dispersion.incidence_offset
    return aircraft.replace(**changes)


# ---------------------------------------------------------------------------------------------- sampling


@dataclasses.dataclass(frozen=True)
class Distribution:
    """A per-lane distribution of one number (host side).

    kind: "constant" (``a`` is the value), "normal" (mean ``a``, std ``b``,
    optionally truncated to [low, high]) or "uniform" (on [a, b]).
    ``jaxflight.montecarlo.Dist`` has the same fields (``Distribution.of`` converts any such object).
    """

    kind: str = "constant"
    a: float = 0.0
    b: float = 0.0
    low: float = -math.inf
    high: float = math.inf

    @staticmethod
    def of(dist) -> Distribution:
        """A ``Distribution`` from any object with ``kind, a, b, low, high`` (e.g. a scenario's ``Dist``)."""
        if isinstance(dist, Distribution):
            return dist
        if getattr(dist, "from_trim", False):
            raise ValueError("a \"trim\" value must be resolved first (montecarlo.scenario.resolve_trim)")
        return Distribution(str(dist.kind), float(dist.a), float(dist.b), float(dist.low), float(dist.high))

    @property
    def is_constant(self) -> bool:
        return self.kind == "constant" or (self.kind == "normal" and self.b == 0.0) or \
            (self.kind == "uniform" and self.a == self.b)

    @property
    def value(self) -> float:
        """The value of a constant distribution (a normal of std 0 clipped to [low, high])."""
        if self.kind == "uniform":
            return 0.5 * (self.a + self.b)
        if self.kind == "normal":
            return min(max(self.a, self.low), self.high)
        return self.a


def stream_id(name: str) -> int:
    """The 31-bit sub-stream id of a named quantity (``fold_in(lane_key, stream_id(name))``)."""
    return zlib.crc32(name.encode()) & 0x7FFFFFFF


def draw(dist, lane_key, name: str):
    """One lane's draw of ``dist`` from the sub-stream ``name`` of ``lane_key``.

    Returns a Python float when the distribution is constant (so that it folds into
    the compiled step), else a () float array. Each named quantity has its own
    sub-stream, so adding a dispersion never changes the draws of another.
    """
    dist = Distribution.of(dist)
    if dist.is_constant:
        return float(dist.value)
    k = jax.random.fold_in(lane_key, stream_id(name))
    if dist.kind == "uniform":
        return dist.a + (dist.b - dist.a) * jax.random.uniform(k, ())
    if math.isfinite(dist.low) or math.isfinite(dist.high):
        lo = max((dist.low - dist.a) / dist.b, -1e4)
        hi = min((dist.high - dist.a) / dist.b, 1e4)
        return dist.a + dist.b * jax.random.truncated_normal(k, lo, hi, ())
    return dist.a + dist.b * jax.random.normal(k, ())


_ONE, _ZERO = Distribution("constant", 1.0), Distribution("constant", 0.0)


@dataclasses.dataclass(frozen=True)
class ElementGroupSpec:
    """Per-element table and incidence dispersions of a group of elements (host side).

    elements: element names (or ("all",)); cl/cd: C' = scale * C + offset;
    incidence_deg: added to the element's incidence [deg]; shared: one draw
    for the whole group instead of one per element.
    """

    elements: tuple = ("all",)
    cl_scale: Distribution = _ONE
    cl_offset: Distribution = _ZERO
    cd_scale: Distribution = _ONE
    cd_offset: Distribution = _ZERO
    incidence_deg: Distribution = _ZERO
    shared: bool = False


#: The distribution fields of ``ElementGroupSpec`` and the ``Dispersion`` field each feeds.
GROUP_FIELDS = (("cl_scale", "cl_scale"), ("cl_offset", "cl_offset"), ("cd_scale", "cd_scale"),
                ("cd_offset", "cd_offset"), ("incidence_deg", "incidence_offset"))
#: Whole-aircraft distribution fields of ``DispersionSpec``.
SPEC_FIELDS = ("mass_scale", "inertia_scale", "cg_shift_x", "cg_shift_y", "cg_shift_z", "thrust_scale")


@dataclasses.dataclass(frozen=True)
class DispersionSpec:
    """The distributions of a ``Dispersion`` (host side; ``sample_dispersion`` draws from it).

    mass_scale, inertia_scale, thrust_scale: factors [-]; cg_shift_x/y/z: CG
    displacement, body x fwd / y port / z up [m]; elements: ``ElementGroupSpec``
    groups. ``DispersionSpec.of`` converts any object with these fields (such
    as ``jaxflight.montecarlo.Dispersions``).
    """

    mass_scale: Distribution = _ONE
    inertia_scale: Distribution = _ONE
    cg_shift_x: Distribution = _ZERO
    cg_shift_y: Distribution = _ZERO
    cg_shift_z: Distribution = _ZERO
    thrust_scale: Distribution = _ONE
    elements: tuple = ()

    @staticmethod
    def of(spec) -> DispersionSpec:
        """A ``DispersionSpec`` from any object with its fields (e.g. a scenario's ``Dispersions``)."""
        if isinstance(spec, DispersionSpec):
            return spec
        groups = tuple(ElementGroupSpec(tuple(g.elements), *(Distribution.of(getattr(g, f)) for f, _ in GROUP_FIELDS),
                                        bool(g.shared)) for g in spec.elements)
        return DispersionSpec(*(Distribution.of(getattr(spec, f)) for f in SPEC_FIELDS), groups)


def group_members(group: ElementGroupSpec, element_names) -> list:
    """Element indices of ``group`` (host side; ``ValueError`` naming an unknown element)."""
    names = list(element_names)
    if "all" in group.elements:
        return list(range(len(names)))
    unknown = [n for n in group.elements if n not in names]
    if unknown:
        raise ValueError(f"dispersion elements {unknown} are not elements of the aircraft ({', '.join(names)})")
    return [names.index(n) for n in group.elements]


def _compose(old, new, op, neutral_value):
    """``op(old, new)`` of two draws, skipping neutral constants (``old`` None: not set yet)."""
    if old is None or (isinstance(old, float) and old == neutral_value):
        return new
    if isinstance(new, float) and new == neutral_value:
        return old
    return op(old, new)


def sample_dispersion(key, spec: DispersionSpec, aircraft: Aircraft, prefix: str = "dispersions") -> Dispersion:
    """One lane's ``Dispersion`` drawn from ``spec`` with the lane's key ``key`` (pure; vmap over keys).

    Each quantity comes from its own sub-stream ``fold_in(key, stream_id(name))``:
    ``{prefix}.mass_scale``, ... and ``{prefix}.elements[g].cl_scale`` (shared group)
    or ``{prefix}.elements[g].cl_scale[e]`` (per element e). Constant draws are Python
    floats (folded into the step); fields whose draws are all constant and neutral
    (1 for a scale, 0 for an offset) are None (not dispersed). Incidences are returned in
    radians. The Monte Carlo lane (``prefix`` "dispersions") and the environments use it.

    Groups compose, in order: an element in several groups gets every group's draws, its
    table mapped C -> scale * C + offset by each group in turn (so scale = s1 s2 and
    offset = s2 o1 + o2 for two groups) and its incidence offsets summed. A group's unset
    fields are neutral constants and change nothing (until 2026-12-18 a later group reset an
    earlier one's draws to neutral: the shipped scenario's panel-incidence group cancelled
    its wing C_L / C_D dispersion).
    """
    spec = DispersionSpec.of(spec)
    values = {f: draw(getattr(spec, f), key, f"{prefix}.{f}") for f in SPEC_FIELDS}
    neutral = lambda v, n: isinstance(v, float) and v == n
    fields = {}
    for name in ("mass_scale", "inertia_scale", "thrust_scale"):
        if not neutral(values[name], 1.0):
            fields[name] = values[name]
    cg = (values["cg_shift_x"], values["cg_shift_y"], values["cg_shift_z"])
    if not all(neutral(v, 0.0) for v in cg):
        fields["cg_offset"] = cg
    num = aircraft.num_elements
    entries = {f: [None] * num for f, _ in GROUP_FIELDS}
    for gi, group in enumerate(spec.elements):
        members = group_members(group, aircraft.element_names)
        for e in members:
            new = {f: draw(getattr(group, f), key, f"{prefix}.elements[{gi}].{f}" + ("" if group.shared else f"[{e}]"))
                   for f, _ in GROUP_FIELDS}
            for coefficient in ("cl", "cd"):
                scale, offset = new[f"{coefficient}_scale"], new[f"{coefficient}_offset"]
                old_scale, old_offset = entries[f"{coefficient}_scale"][e], entries[f"{coefficient}_offset"][e]
                entries[f"{coefficient}_scale"][e] = _compose(old_scale, scale, lambda a, b: a * b, 1.0)
                # the earlier offset is scaled by this group's scale: C -> s2 (s1 C + o1) + o2
                scaled = old_offset if old_offset is None or neutral(scale, 1.0) else old_offset * scale
                entries[f"{coefficient}_offset"][e] = _compose(scaled, offset, lambda a, b: a + b, 0.0)
            entries["incidence_deg"][e] = _compose(entries["incidence_deg"][e], new["incidence_deg"],
                                                   lambda a, b: a + b, 0.0)
    for f, name in GROUP_FIELDS:
        scale = math.pi / 180.0 if f == "incidence_deg" else 1.0
        row = tuple(None if v is None else (v * scale if not isinstance(v, float) else float(v) * scale)
                    for v in entries[f])
        if any(v is not None for v in row):
            fields[name] = row
    return Dispersion(**fields)


__all__ = ["AIRCRAFT_FIELDS", "ELEMENT_FIELDS", "Dispersion", "DispersionSpec", "Distribution", "ElementGroupSpec",
           "apply_dispersion", "dispersed_mass_properties", "draw", "element_arm", "element_entry", "group_members",
           "mass_and_inertia_scale", "sample_dispersion", "stream_id", "validate_dispersion"]
