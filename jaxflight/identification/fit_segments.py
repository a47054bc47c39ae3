"""The fit's multiple-shooting problem: segment states, segments, and the normal equations.

Each record is cut into segments of ``segment_length`` samples whose initial
state z (10,) = (h, u, v, w, roll, pitch, heading, p, q, r) is a free variable
(``state_from_z`` / ``z_from_state``); ``segment_predict`` flies one segment
(``jaxflight.core.stepping.fly``: the nominal aircraft and a ``Dispersion`` of the values,
``fit_parameters.flown_model``); ``normal_equations`` assembles the cost,
J^T r and J^T J of all segments, continuity and priors included. See
``jaxflight.identification.fitting`` for the method.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxflight.core.compilation import lazy_jit
from jaxflight.core.dynamics import unflatten_state
from jaxflight.core.state import Controls, State, euler_from_quaternion, quaternion_from_euler
from jaxflight.core.stepping import Flight, ScheduledControls, fly, start
from jaxflight.identification.fit_parameters import flown_model
from jaxflight.identification.records import ANGLE_CHANNELS, CONTROL_CHANNELS, FlightRecord, measure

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
ANGLE_STATE = np.array([0, 0, 0, 0, 1, 1, 1, 0, 0, 0], bool)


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


@dataclasses.dataclass(frozen=True)
class FitConfig:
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


def segments(records: Sequence[FlightRecord], channels: tuple, seg_len: int, defaults: Mapping):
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


def segment_predict(x_ac, zn, seg, nominal, atmosphere, pdata, cfg: FitConfig):
    """Predicted outputs (L, C) and end state z (10,) of one segment.

    x_ac: (P,) normalised aircraft parameters; zn: (10,) normalised initial state.
    """
    values = {}
    for kind, a, b in cfg.kinds:
        values[kind] = pdata["nominal"][a:b] + pdata["scale"][a:b] * x_ac[a:b]
    ac, dispersion = flown_model(nominal, values, pdata["basis"], cfg.ballast)
    z0 = seg["zref"] + pdata["state_scale"] * zn
    s0 = state_from_z(z0)
    L, k = cfg.segment_length, cfg.substeps
    u = seg["controls"]
    sched = Controls(*(jnp.repeat(u[:, i], k) for i in range(len(CONTROL_CHANNELS))))
    flight = Flight(aircraft=ac, dispersion=dispersion, controller=ScheduledControls(sched), atmosphere=atmosphere,
                    dt=seg["dt"] / k,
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
                                            force_body=f, dispersion=dispersion))(pts, ctl, force)
    end = jax.tree_util.tree_map(lambda a: a[L - 1], traj)
    return pred, z_from_state(end)


def _wrap(d, mask):
    return jnp.where(mask, jnp.arctan2(jnp.sin(d), jnp.cos(d)), d)


def normal_equations_impl(x, data, pdata, nominal, atmosphere, cont_scale, freeze_ac, cfg: FitConfig):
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
        return segment_predict(xa, z, s, nominal, atmosphere, pdata, cfg)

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
    r_c = _wrap(zend - zabs_next, jnp.asarray(ANGLE_STATE)) * cw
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


normal_equations = lazy_jit(normal_equations_impl, static_argnames=("cfg",))


__all__ = ["ANGLE_STATE", "CONTINUITY_SIGMA", "FD_STEP", "STATE_NAMES", "STATE_PRIOR_SIGMA", "STATE_SCALE", "FitConfig",
           "normal_equations", "normal_equations_impl", "segment_predict", "segments", "state_from_z",
           "z_from_state"]
