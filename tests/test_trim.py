"""Trim (jaxflight.trim), linearisation and modes (jaxflight.linearize), and ``jaxflight trim``.

All in float64 (``jax.enable_x64`` per test). References are external: the
core simulator (``jaxflight.rollout`` with RK4, ``jaxflight.loads``),
``scipy.optimize.root`` on the same residual, central finite differences,
and Lanchester's phugoid period; never numbers this code printed.
"""

from __future__ import annotations

import csv
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize
from tolerances import (
    DERIVATIVE_PATHS_ATOL,
    F64_IDENTITY,
    F64_JACOBIAN_MODES,
    F64_LOADS_ATOL,
    F64_MOMENT_ATOL,
    FINITE_DIFFERENCE_ATOL,
    FINITE_DIFFERENCE_RTOL,
    PHYSICS_TURN_LOAD_FACTOR_RTOL,
    SCIPY_ROOT_ATOL,
    TRIM_SOLVER_TOL,
    TURN_RATE_FLOWN_ATOL,
    TURN_RATE_FLOWN_RTOL,
)

import jaxflight as jf

# the modules (the package attributes jaxflight.trim / jaxflight.linearize are the functions)
from jaxflight.analysis import linearization as lin
from jaxflight.analysis import trimming as T
from jaxflight.core.compilation import compiler_options

G = 9.80665


@pytest.fixture(autouse=True)
def _x64():
    with jax.enable_x64(True):
        yield


@pytest.fixture(scope="module")
def aircraft():
    with jax.enable_x64(True):
        return jf.bourg()


# the core's loads, jitted once for one point (shared by several tests)
core_loads = jax.jit(lambda ac, s, u: jf.loads(ac, s, u))


# --- 1. trimmed flight stays trimmed in the core simulator -------------------------------------

def test_trimmed_states_hold_for_60_s_with_rk4(aircraft):
    """Each converged trim, flown 60 s by ``jaxflight.rollout`` (RK4, dt = 0.01 s) with its controls.

    Bounds (stated, checked every second): altitude within 1 mm of the steady
    path h0 + V sin(gamma) t, airspeed within 0.1 mm/s of the trim airspeed,
    bank within 1e-6 rad of the trim bank. These are tight because a trim is
    an exact equilibrium (residual < 1e-10): what grows is only rounding,
    through the unstable modes this aircraft has (spiral doubling in ~10-35 s,
    a phugoid doubling in ~100 s at low speed, see test_modes_*), about 100x
    in 60 s from ~1e-12.

    One atmosphere of constant density (ISA's at 1000 m) is used for all the
    points: in level flight it is the same as ISA; in a climb or descent ISA's
    density changes with height, so a point trimmed for 1000 m is steady only
    while near 1000 m (measured: ~9 m and ~1 m/s of drift in 60 s at 5 deg of
    climb); with constant density the steady climb is an exact equilibrium
    too. One atmosphere also keeps this test to one RK4 compilation.
    """
    atm = jf.ConstantAtmosphere(float(jf.ISA().density(1000.0)))
    # inside the default plane's envelope at 1000 m (180 hp: top speed about 77 m/s, best climb about 3.5 deg)
    level = T.trim(aircraft, jnp.array([40.0, 60.0, 72.0]), 1000.0, atmosphere=atm)
    # (at 60 m/s coordinated turns near 45 deg of bank are nearly singular for this plane: its rudder turns the
    # whole fin, so only the fuselage's drag tells sideslip from rudder; the solver stalls at 8e-4 there)
    turns = T.trim(aircraft, 60.0, 1000.0, bank_angle=jnp.radians(jnp.array([-40.0, 30.0, 40.0])), atmosphere=atm)
    climbs = T.trim(aircraft, 60.0, 1000.0, jnp.radians(jnp.array([-0.5, 2.0, 3.0])), atmosphere=atm)
    res = jax.tree_util.tree_map(lambda *x: jnp.concatenate(x), level, turns, climbs)
    assert np.all(np.asarray(res.status) == T.TRIM_CONVERGED), res.describe()

    sim = jax.jit(jax.vmap(lambda s, u: jf.rollout(aircraft, s, u, 0.01, 6000, integrator="rk4", record_every=100,
                                                   atmosphere=atm)))
    final, traj = sim(res.state, res.controls)
    assert np.all(np.asarray(final.status) == 0)
    t = np.arange(1, 61, dtype=np.float64)
    v0 = np.asarray(res.airspeed)[:, None]
    h0 = np.asarray(res.altitude)[:, None]
    gamma = np.asarray(res.flight_path_angle)[:, None]
    h = np.asarray(traj.position[..., 2])
    speed = np.linalg.norm(np.asarray(traj.velocity), axis=-1)
    bank = np.asarray(jf.euler_from_quaternion(traj.quaternion)[0])
    assert np.max(np.abs(h - (h0 + v0 * np.sin(gamma) * t))) < 1e-3
    assert np.max(np.abs(speed - v0)) < 1e-4
    assert np.max(np.abs(bank - np.asarray(res.bank_angle)[:, None])) < 1e-6
    # the turns really turn, at the trimmed rate (heading from the world velocity)
    vel = np.asarray(traj.velocity[3:6])
    track = np.unwrap(np.arctan2(-vel[..., 1], vel[..., 0]), axis=1)
    rate = (track[:, -1] - track[:, 0]) / (t[-1] - t[0])
    np.testing.assert_allclose(rate, np.asarray(turns.turn_rate), rtol=TURN_RATE_FLOWN_RTOL, atol=TURN_RATE_FLOWN_ATOL)


# --- 2. the residual is the physics of the core loads ------------------------------------------

def test_trim_points_are_steady_under_core_loads(aircraft):
    """``jaxflight.loads`` (the core, not the trim residual) at the trimmed states: steady-turn balance."""
    res = T.trim(aircraft, jnp.array([45.0, 60.0, 60.0, 60.0]), jnp.array([0.0, 1000.0, 1000.0, 3000.0]),
                 jnp.radians(jnp.array([0.0, 0.0, 0.0, 1.5])), bank_angle=jnp.radians(jnp.array([0.0, 0.0, 40.0, 0.0])))
    assert np.all(np.asarray(res.converged))
    inertia = np.asarray(aircraft.inertia)
    for i in range(4):
        p = res.point(i)
        ld = core_loads(aircraft, p.state, p.controls)
        v = np.asarray(p.state.velocity)
        q = np.asarray(p.state.quaternion)
        omega_b = np.asarray(p.state.angular_velocity)
        rot = _rotation(q)
        omega_w = rot @ omega_b
        # world: m dv/dt = F with dv/dt = omega_w x v (a steady turn), body: M = omega x (I omega)
        np.testing.assert_allclose(np.asarray(ld.force) / float(aircraft.mass), np.cross(omega_w, v), atol=F64_LOADS_ATOL)
        np.testing.assert_allclose(np.asarray(ld.moment), np.cross(omega_b, inertia @ omega_b), atol=F64_MOMENT_ATOL)
        # climb angle and turn rate of the state are the requested ones
        np.testing.assert_allclose(math.asin(v[2] / np.linalg.norm(v)), float(p.flight_path_angle), atol=F64_IDENTITY)
        np.testing.assert_allclose(-omega_w[2], float(p.turn_rate), atol=F64_IDENTITY)
        assert not bool(ld.stall)


def _rotation(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def test_residual_jacobian_is_the_core_derivative(aircraft):
    """The solver's exact Jacobian (jacfwd through the core's element-loads rule) against central
    differences of the residual, at a trimmed point and off it."""
    res = jf.trim(aircraft, 55.0, 1000.0, bank_angle=math.radians(20.0), method="newton")
    x0 = np.array([float(res.alpha), float(res.beta), float(res.controls.throttle), float(res.controls.elevator),
                   float(res.controls.aileron), float(res.controls.rudder), float(res.turn_rate)])
    f = jax.jit(lambda x: jf.trim_residual(aircraft, x, airspeed=55.0, altitude=1000.0,
                                           bank_angle=math.radians(20.0)))
    for x in (x0, x0 + np.array([0.02, -0.01, 0.05, 0.03, -0.02, 0.04, 0.01])):
        jac = np.asarray(jax.jacfwd(f)(jnp.asarray(x)))
        h = 1e-6
        central = np.stack([(np.asarray(f(jnp.asarray(x + h * e))) - np.asarray(f(jnp.asarray(x - h * e)))) / (2 * h)
                            for e in np.eye(7)], axis=1)
        np.testing.assert_allclose(jac, central, rtol=FINITE_DIFFERENCE_RTOL, atol=FINITE_DIFFERENCE_ATOL)
        np.testing.assert_allclose(jax.jacrev(f)(jnp.asarray(x)), jac, rtol=F64_JACOBIAN_MODES, atol=F64_JACOBIAN_MODES)


# --- 3. agreement with scipy.optimize.root ------------------------------------------------------

CASES = [  # airspeed, altitude, gamma [deg], bank [deg] or turn rate [deg/s], mode
    (45.0, 0.0, 0.0, 0.0, "bank"),
    (60.0, 2000.0, 2.0, 0.0, "bank"),
    (60.0, 1000.0, 0.0, 30.0, "bank"),
    (55.0, 500.0, 0.0, -12.0, "turn_rate"),
]


def test_agrees_with_scipy_root(aircraft):
    """Same residual (physical unknowns, no reparametrisation), solved by MINPACK's hybrd from a generic start."""
    residual = jax.jit(functools.partial(T.trim_residual, aircraft), static_argnames=("mode",))
    for v, h, gamma, turn, mode in CASES:
        kw = dict(airspeed=v, altitude=h, flight_path_angle=math.radians(gamma))
        if mode == "bank":
            ours = T.trim(aircraft, bank_angle=math.radians(turn), tol=1e-12, **kw)
            last = ours.turn_rate
            guess = G * math.tan(math.radians(turn)) / v
            kw["bank_angle"] = math.radians(turn)
        else:
            ours = T.trim(aircraft, turn_rate=math.radians(turn), tol=1e-12, **kw)
            last = ours.bank_angle
            guess = math.atan(math.radians(turn) * v / G)
            kw["turn_rate"] = math.radians(turn)
        assert int(ours.status) == T.TRIM_CONVERGED, ours.describe()
        x_ours = np.array([float(x) for x in (ours.alpha, ours.beta, ours.controls.throttle, ours.controls.elevator,
                                               ours.controls.aileron, ours.controls.rudder, last)])
        kw = {k: jnp.asarray(val) for k, val in kw.items()}
        fun = lambda x, kw=kw, mode=mode: np.asarray(residual(jnp.asarray(x), mode=mode, **kw))
        sol = scipy.optimize.root(fun, [0.03, 0.0, 0.3, 0.0, 0.0, 0.0, guess], method="hybr",
                                  options={"xtol": 1e-14, "maxfev": 4000})
        assert np.max(np.abs(sol.fun)) < 1e-9, (sol.message, sol.fun)
        np.testing.assert_allclose(x_ours, sol.x, rtol=0, atol=SCIPY_ROOT_ATOL)
        # and our answer zeroes the residual too
        assert np.max(np.abs(fun(x_ours))) < 1e-11


# --- 4. infeasible points say why ----------------------------------------------------------------

def test_infeasible_points_report_the_reason(aircraft):
    speed = jnp.array([20.0, 34.0, 100.0, 60.0, 60.0, 60.0])
    altitude = jnp.array([1000.0, 3000.0, 5000.0, 1000.0, 1000.0, 1000.0])
    gamma = jnp.radians(jnp.array([0.0, 0.0, 58.0, -10.0, 0.0, 0.0]))
    res = T.trim(aircraft, speed, altitude, gamma)
    status, limits = np.asarray(res.status), np.asarray(res.limits)
    assert np.all(status[:4] == T.TRIM_INFEASIBLE), res.describe()
    assert np.all(np.asarray(res.residual)[:4] > 1e-3)
    # 20 m/s is below the stall speed (about 30 m/s: W = 0.5 rho V^2 S C_Lmax with C_Lmax = 1.43)
    assert limits[0] & T.LIMIT_STALL
    # 34 m/s at 3000 m needs more than full up elevator while the wing is not yet at its critical angle
    assert limits[1] & T.LIMIT_ELEVATOR_UP and not limits[1] & T.LIMIT_STALL
    assert float(res.alpha[1]) < float(T.alpha_limits(aircraft)[1]) - math.radians(2.0)
    # a 58 deg climb at 5000 m needs more than full throttle (T_max = 0.6 x 13.3 kN < W sin 58 = 8.2 kN);
    # a 10 deg descent needs less than idle (the airframe glides at about 5 deg)
    assert limits[2] & T.LIMIT_THROTTLE_FULL
    assert limits[3] & T.LIMIT_THROTTLE_IDLE
    assert "throttle_idle" in res.describe()[3] and "stall" in res.describe()[0]
    # the controls of an infeasible point are still inside their ranges (never a silent wrong answer)
    for name in ("elevator", "aileron", "rudder"):
        assert np.all(np.abs(np.asarray(getattr(res.controls, name))) <= 1.0)
    assert np.all((np.asarray(res.controls.throttle) >= 0) & (np.asarray(res.controls.throttle) <= 1))
    # feasible neighbours converge
    assert np.all(status[4:] == T.TRIM_CONVERGED)
    # out of iterations is its own status, not "converged" and not "infeasible"
    short = T.trim(aircraft, jnp.array([40.0, 60.0]), 1000.0, max_iterations=4, polish=False)
    assert np.all(np.asarray(short.status) == T.TRIM_MAX_ITERATIONS)
    assert np.all(np.asarray(short.residual) > 1e-10)


def test_stall_limit_agrees_with_the_lift_equation(aircraft):
    """A coordinated 60 deg bank (n = 2) at 40 m/s needs C_L beyond the wing's maximum: stall."""
    res = T.trim(aircraft, jnp.array([38.0, 55.0]), 0.0, bank_angle=math.radians(60.0))
    # n W <= 0.5 rho V^2 S_wing C_Lmax(1.43) + tail lift: at 38 m/s the wing alone would need C_L = 1.9
    wing_area = float(jnp.sum(aircraft.area[:4]))
    cl_needed = 2.0 * float(aircraft.mass) * G / (0.5 * 1.225 * 38.0 ** 2 * wing_area)
    assert cl_needed > 1.43 * 1.2
    assert int(res.status[0]) == T.TRIM_INFEASIBLE and int(res.limits[0]) & (T.LIMIT_STALL | T.LIMIT_ELEVATOR_UP)
    assert int(res.status[1]) == T.TRIM_CONVERGED
    # n = 1 / cos(bank) = 2, to 0.5 %: exact for the bank of the lift vector, which differs from the
    # body's Euler bank by the small pitch and sideslip of the trimmed turn
    np.testing.assert_allclose(float(res.load_factor[1]), 2.0, rtol=PHYSICS_TURN_LOAD_FACTOR_RTOL)


def test_bad_inputs_are_rejected(aircraft):
    with pytest.raises(ValueError, match="not both"):
        T.trim(aircraft, 50.0, bank_angle=0.1, turn_rate=0.1)
    with pytest.raises(ValueError, match="airspeed"):
        T.trim(aircraft, jnp.array([50.0, -1.0]))
    with pytest.raises(ValueError, match="finite"):
        T.trim(aircraft, 50.0, altitude=float("nan"))
    with pytest.raises(ValueError, match="bank_angle"):
        T.trim(aircraft, 50.0, bank_angle=math.radians(85.0))
    with pytest.raises(ValueError, match="method"):
        T.trim(aircraft, 50.0, method="magic")


def test_batched_api_broadcasts(aircraft):
    res = jf.trim(aircraft, airspeed=jnp.array([[40.0], [50.0], [60.0]]), altitude=jnp.array([0.0, 2000.0]))
    assert res.shape == (3, 2)
    assert res.state.position.shape == (3, 2, 3) and res.state.quaternion.shape == (3, 2, 4)
    assert res.controls.elevator.shape == (3, 2) and res.residual_vector.shape == (3, 2, 7)
    assert np.all(np.asarray(res.converged))
    np.testing.assert_allclose(np.asarray(res.state.position[..., 2]), [[0.0, 2000.0]] * 3)
    # the same points one by one
    one = jf.trim(aircraft, 50.0, 2000.0)
    np.testing.assert_allclose(float(one.controls.elevator), float(res.controls.elevator[1, 1]), atol=TRIM_SOLVER_TOL)


# --- 5. implicit-function gradients against central differences -------------------------------

def test_implicit_gradients_match_central_differences(aircraft):
    """d(throttle, elevator, alpha, aileron) / d(static thrust, fuselage mass, wing incidence, airspeed).

    Level flight at 60 m/s and a 30 deg banked turn, reverse mode (``jax.jacrev``
    through the custom_jvp). Central differences with a relative step of 1e-4
    of trims converged to 1e-13 (truncation ~1e-8, solver noise ~1e-9 relative).
    """
    def solve(p, tol=None):
        ac = aircraft.replace(static_thrust=p[0], element_mass=aircraft.element_mass.at[7].set(p[1]),
                              incidence=aircraft.incidence.at[:4].set(p[2])).with_mass_properties()
        r = T.trim(ac, p[3], 1000.0, bank_angle=jnp.radians(jnp.array([0.0, 30.0])), tol=tol)
        return jnp.concatenate([r.controls.throttle, r.controls.elevator, r.alpha, r.controls.aileron])

    p0 = jnp.array([float(aircraft.static_thrust), float(aircraft.element_mass[7]), float(aircraft.incidence[0]), 60.0])
    # jitted as one program with the solver's compiler options (half the compile time of an unjitted
    # jacrev, whose inner jits cannot take options); the same derivative rule either way
    jac = np.asarray(jax.jit(jax.jacrev(solve), compiler_options=compiler_options())(p0))
    fd = np.zeros_like(jac)
    for k in range(4):
        h = 1e-4 * abs(float(p0[k]))
        e = jnp.zeros(4).at[k].set(h)
        fd[:, k] = (np.asarray(solve(p0 + e, 1e-13)) - np.asarray(solve(p0 - e, 1e-13))) / (2 * h)
    # relative 1e-5; entries that vanish by symmetry (d aileron in level flight) get an absolute
    # floor of 1e-7 of the largest derivative with respect to the same parameter
    floor = 1e-7 * np.max(np.abs(fd), axis=0, keepdims=True)
    bad = np.abs(jac - fd) > 1e-5 * np.abs(fd) + floor
    assert not bad.any(), (jac, fd)
    assert np.all(np.abs(jac).sum(axis=0) > 0)


# --- 6. linearisation and modes -------------------------------------------------------------------

def _f12_core(aircraft, x, u):
    """The 12-state derivative from the core ``jaxflight.loads`` (an independent implementation)."""
    state = lin.vector_to_state(jnp.asarray(x))
    ld = core_loads(aircraft, state, lin.vector_to_controls(jnp.asarray(u)))
    q = np.asarray(state.quaternion)
    rot = _rotation(q)
    vb, wb = np.asarray(x[:3]), np.asarray(x[3:6])
    acc_b = rot.T @ (np.asarray(ld.force) / float(aircraft.mass))
    inertia = np.asarray(aircraft.inertia)
    wdot = np.linalg.solve(inertia, np.asarray(ld.moment) - np.cross(wb, inertia @ wb))
    phi, theta = x[6], x[7]
    # Euler rates from FLU body rates: convert to FRD (p, -q, -r) and use the textbook kinematics
    p, qf, rf = wb[0], -wb[1], -wb[2]
    phid = p + math.tan(theta) * (qf * math.sin(phi) + rf * math.cos(phi))
    thetad = qf * math.cos(phi) - rf * math.sin(phi)
    psid = (qf * math.sin(phi) + rf * math.cos(phi)) / math.cos(theta)
    return np.concatenate([acc_b - np.cross(wb, vb), wdot, [phid, thetad, psid], np.asarray(state.velocity)])


def test_linearization_matches_finite_differences_of_core_model(aircraft):
    res = T.trim(aircraft, jnp.array([60.0]), 1000.0, bank_angle=math.radians(20.0))
    model = lin.linearize(aircraft, res).point(0)
    x0, u0 = np.asarray(model.x0), np.asarray(model.u0)
    np.testing.assert_allclose(_f12_core(aircraft, x0, u0), np.asarray(model.x_dot0), atol=DERIVATIVE_PATHS_ATOL)
    steps = np.array([1e-4] * 3 + [1e-6] * 3 + [1e-6] * 3 + [1e-2] * 3)
    for j in range(12):
        e = np.zeros(12)
        e[j] = steps[j]
        col = (_f12_core(aircraft, x0 + e, u0) - _f12_core(aircraft, x0 - e, u0)) / (2 * steps[j])
        np.testing.assert_allclose(np.asarray(model.A)[:, j], col, rtol=FINITE_DIFFERENCE_RTOL,
                                   atol=FINITE_DIFFERENCE_ATOL)
    for j in (0, 2, 3):  # throttle, elevator, rudder (aileron sits on its table kink at 0)
        e = np.zeros(5)
        e[j] = 1e-6
        col = (_f12_core(aircraft, x0, u0 + e) - _f12_core(aircraft, x0, u0 - e)) / 2e-6
        np.testing.assert_allclose(np.asarray(model.B)[:, j], col, rtol=FINITE_DIFFERENCE_RTOL,
                                   atol=FINITE_DIFFERENCE_ATOL)


def test_modes_are_the_classic_five(aircraft):
    res = T.trim(aircraft, jnp.array([40.0, 60.0, 75.0]), 1000.0)
    models = lin.linearize(aircraft, res)
    for i, v in enumerate((40.0, 60.0, 75.0)):
        found = lin.modes(models.point(i))
        names = [md.name for md in found]
        assert sorted(names) == sorted(lin.MODE_NAMES), names
        by = {md.name: md for md in found}
        sp, ph, dr = by["short period"], by["phugoid"], by["dutch roll"]
        assert sp.oscillatory and ph.oscillatory and dr.oscillatory
        assert sp.natural_frequency > 5 * ph.natural_frequency
        assert by["roll subsidence"].eigenvalue.real < -1.0 and not by["spiral"].oscillatory
        assert by["short period"].longitudinal > 0.9 and by["dutch roll"].longitudinal < 0.1
        # Lanchester's phugoid period, 2 pi V / (sqrt(2) g): an approximation (drag neglected), to 20 %
        lanchester = 2 * math.pi * v / (math.sqrt(2) * G)
        assert abs(ph.period / lanchester - 1) < 0.2, (ph.period, lanchester)
        # the eigenvalues are those of the 8x8 block
        eig = np.sort_complex(np.linalg.eigvals(np.asarray(models.A[i])[:8, :8]))
        for md in found:
            assert np.min(np.abs(eig - md.eigenvalue)) < 1e-9
            if md.time_to_half is not None:
                np.testing.assert_allclose(md.time_to_half, math.log(2) / -md.eigenvalue.real)
    text = lin.format_modes(found)
    assert "short period" in text and "spiral" in text


# --- 7. the command line ----------------------------------------------------------------------------

def test_cli_trim_writes_table_and_plots(tmp_path, capsys):
    from jaxflight.cli import main

    code = main(["trim", "--airspeed", "28:60:5", "--altitude", "0,1000", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert code == 0
    assert "short period" in out and "phugoid" in out and "spiral" in out
    with open(tmp_path / "trim.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 10
    assert rows[0]["reason"].startswith("infeasible") and "elevator_full_up" in rows[0]["reason"]
    assert all(r["status"] == "0" for r in rows if float(r["airspeed_m_s"]) >= 36)
    for name in ("trim_curves.png", "power_required.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("argv, message", [
    (["--airspeed", "30:90"], "start:stop:count"),
    (["--airspeed", "30:90:x"], "integer"),
    (["--airspeed=-5,40"], "> 0"),
    (["--airspeed", "40", "--bank", "95"], "80 deg"),
    (["--airspeed", "40", "--flap", "2"], "[-1, 1]"),
    (["--airspeed", "40", "--aircraft", "/no/such.toml"], "no such file"),
])
def test_cli_trim_rejects_bad_input(argv, message, capsys):
    from jaxflight.cli import main

    assert main(["trim"] + argv) == 2
    assert message in capsys.readouterr().err


def test_parse_grid():
    from jaxflight.cli.trim import parse_grid

    np.testing.assert_allclose(parse_grid("30:90:61", "airspeed"), np.linspace(30, 90, 61))
    np.testing.assert_allclose(parse_grid("0,3000", "altitude"), [0, 3000])
    np.testing.assert_allclose(parse_grid("0,1000:3000:3", "altitude"), [0, 1000, 2000, 3000])
