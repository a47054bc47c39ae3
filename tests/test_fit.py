"""Parameter fitting (issue 5): records, manoeuvres, the TOML writer and synthetic recovery.

The recovery test flies the default identification set (elevator 3-2-1-1,
aileron, rudder and throttle doublets, 8 s at 20 Hz) with a "true" aircraft
whose wing/elevator/fin lift (+4 %, -5 %, +5 %), wing drag (+15 %), mass (+3 %) and
CG (+5 cm x, +2 cm z) differ from the nominal one, adds the sensors' white noise
(``records.TYPICAL_NOISE``), fits from the nominal aircraft, and checks the
error bands and the reported uncertainties over several noise draws. Every fit
here shares one configuration, so the simulator is compiled once.
"""

from __future__ import annotations

import json
import math

import jax
import numpy as np
import pytest
from tolerances import F64_CLOSED_FORM, F64_IDENTITY, F64_REORDERED, F64_SHORT_CHAIN, FIT_PREDICTION_ATOL

import jaxflight as jf
from jaxflight.core.aero import thrust_force
from jaxflight.identification import fitting as ft
from jaxflight.identification import manoeuvres as mn
from jaxflight.identification import records as rc
from jaxflight.io.aircraft_writer import aircraft_to_toml, write_aircraft

GROUPS = {"wing": [0, 1, 2, 3], "elevator": [4, 5], "fin": [6]}
FREE = "cl_scale,cd_scale,mass,cg"
CHANNELS = ("airspeed", "altitude", "alpha", "beta", "roll", "pitch", "heading", "p", "q", "r", "ax", "ay", "az")
#: error bands the fit must meet in every trial (relative for scales and mass, metres for the CG):
#: about 2.5-3 sigma of the uncertainty the fit reports for this identification set
#: (``manoeuvres.DEFAULT_SET``, 8 s at the sensors' noise), which
#: ``test_true_values_inside_reported_uncertainty`` checks against the truth. Measured sigma:
#: 0.008 (wing), 0.010 (elevator), 0.012 (fin), 0.037 (wing C_D), 0.6 % (mass), 0.3 mm (cg_x),
#: 10 mm (cg_z). (With finite wings a section's C_L scale moves an element's lift by only
#: 1 / (1 + a0 / (pi e AR)) of it: 0.66 for the tail.)
BANDS = {"cl_scale[wing]": 0.025, "cl_scale[elevator]": 0.03, "cl_scale[fin]": 0.035, "cd_scale[wing]": 0.1,
         "mass": 0.015, "cg_x": 0.01, "cg_z": 0.03}
TRIALS = 3


def _truth_params(ac):
    return {"cl_scale[wing]": 1.04, "cl_scale[elevator]": 0.95, "cl_scale[fin]": 1.05, "cd_scale[wing]": 1.15,
            "mass": 1.03 * float(ac.mass), "cg_x": float(ac.cg[0]) + 0.05, "cg_z": float(ac.cg[2]) + 0.02}


@pytest.fixture(scope="module")
def synthetic():
    """Nominal and true aircraft, the true values, and a record factory (noise seed -> records)."""
    with jax.enable_x64(True):
        ac = jf.bourg()
        truth_p = _truth_params(ac)
        truth = ft.apply_parameters(ac, truth_p, groups=GROUPS)
        trim = jf.trim(truth, 45.0, 1000.0)
        assert bool(trim.converged)
        ms = mn.identification_set(trim, duration=8.0, dt=0.05)

        def make(seed):
            with jax.enable_x64(True):
                return [rc.simulate_record(truth, m.state, m.controls, m.dt, channels=CHANNELS, substeps=2,
                                           integrator="euler", seed=1000 * seed + i, name=m.name)
                        for i, m in enumerate(ms)]

        return ac, truth, truth_p, make


@pytest.fixture(scope="module")
def fits(synthetic):
    ac, _, _, make = synthetic
    with jax.enable_x64(True):
        return [ft.fit(ac, make(seed), free=FREE, groups=GROUPS, priors={"cd_scale": 0.2}, adam_steps=10,
                       finish_steps=40, progress=False) for seed in range(TRIALS)]


# ----------------------------------------------------------------------------- synthetic recovery


def test_recovers_true_parameters_within_bands(synthetic, fits):
    ac, _, truth_p, _ = synthetic
    for res in fits:
        assert res.converged, res.message
        assert abs(res.chi2 / res.dof - 1.0) < 0.1, "residuals must be at the stated noise level"
        for label, band in BANDS.items():
            true = truth_p[label]
            err = res.params[label] - true
            if label.startswith("cg"):
                assert abs(err) < band, (label, res.params[label], true)
            else:
                assert abs(err) / abs(true) < band, (label, res.params[label], true)
        # the fit moved from the nominal aircraft towards the truth on every perturbed parameter
        for label in BANDS:
            assert abs(res.params[label] - truth_p[label]) < abs(res.nominal[label] - truth_p[label])


def test_true_values_inside_reported_uncertainty(synthetic, fits):
    _, _, truth_p, _ = synthetic
    inside, total = 0, 0
    for res in fits:
        for label in res.labels:
            true = truth_p.get(label, res.nominal[label])
            z = (res.params[label] - true) / res.std[label]
            assert abs(z) < 4.0, (label, z)
            inside += abs(z) < 2.0
            total += 1
    assert inside / total >= 0.8, f"only {inside}/{total} within 2 sigma"
    # sizes of the intervals: the bands above are several sigma wide
    res = fits[0]
    assert res.std["cl_scale[wing]"] < 0.012 and res.std["mass"] / res.params["mass"] < 0.01
    assert np.all(np.linalg.eigvalsh(res.covariance) > 0)


def test_fitted_aircraft_matches_parameters_and_writes(synthetic, fits, tmp_path):
    ac, truth, _, _ = synthetic
    res = fits[0]
    with jax.enable_x64(True):
        fitted = jf.load_aircraft(write_aircraft(res.aircraft, tmp_path / "fitted.toml"))
        np.testing.assert_allclose(float(fitted.mass), res.params["mass"], rtol=F64_IDENTITY)
        np.testing.assert_allclose(np.asarray(fitted.cg), [res.params["cg_x"], res.params["cg_y"],
                                                           res.params["cg_z"]], atol=F64_IDENTITY)
        ratio = np.asarray(fitted.tables.cl[0]) / np.where(ac.tables.cl[0] == 0, 1, np.asarray(ac.tables.cl[0]))
        np.testing.assert_allclose(ratio[np.asarray(ac.tables.cl[0]) != 0], res.params["cl_scale[wing]"],
                                   rtol=F64_IDENTITY)
    # residual bookkeeping: one prediction per sample of every measured channel
    for rec, pred in zip(res.records, res.predictions):
        assert set(pred) == set(rec.outputs)
        assert all(np.all(np.isfinite(v)) for v in pred.values())
    assert res.rms_residual["q"] < 1.3 * rc.TYPICAL_NOISE["q"]
    assert len(res.loss_history) == len(res.phase_history) and res.loss_history[-1] < res.loss_history[0]


def test_lbfgs_finisher_reduces_cost(synthetic):
    ac, _, _, make = synthetic
    with jax.enable_x64(True):
        records = make(7)
        res = ft.fit(ac, records, free=FREE, groups=GROUPS, priors={"cd_scale": 0.2}, adam_steps=10,
                     finisher="lbfgs", finish_steps=8, progress=False)
    lb = [h for h, p in zip(res.loss_history, res.phase_history) if p == "lbfgs"]
    assert lb and lb[-1] < lb[0] and all(b <= a for a, b in zip(lb, lb[1:]))


def test_partial_observation(synthetic):
    """Only airspeed, altitude, pitch and pitch rate of two longitudinal manoeuvres (no alpha, no
    accelerometers, no lateral channels): the unmeasured states are free segment variables, the
    residuals reach the noise level and the truth lies within 4 (wider) reported sigmas. (One
    noise draw; its own chi^2 is 2.4 sigma high, and cg_x comes out about 3 sigma low.)"""
    ac, _, truth_p, make = synthetic
    keep = ("airspeed", "altitude", "pitch", "q")
    full = make(5)
    records = [r.replace(outputs={c: r.outputs[c] for c in keep}, noise={c: r.noise[c] for c in keep})
               for r in (full[0], full[3])]
    with jax.enable_x64(True):
        res = ft.fit(ac, records, free="cl_scale,cd_scale,mass,cg", groups={"wing": [0, 1, 2, 3], "elevator": [4, 5]},
                     priors={"cg": 0.1, "cd_scale": 0.2}, adam_steps=0, finish_steps=60, progress=False)
    assert abs(res.chi2 / res.dof - 1) < 0.2 and res.loss_history[-1] < 0.05 * res.loss_history[0]
    for label in ("cl_scale[wing]", "cl_scale[elevator]", "cd_scale[wing]", "mass", "cg_x"):
        z = (res.params[label] - truth_p[label]) / res.std[label]
        assert abs(z) < 4.0, (label, res.params[label], truth_p[label], res.std[label])
    assert res.std["mass"] > fits_std_floor(res)  # less information than with accelerometers
    assert set(res.predictions[0]) == set(keep)


def fits_std_floor(res):
    """The mass sigma of the fully instrumented case is about 0.25 % (see the bands test)."""
    return 0.0025 * res.params["mass"]


# ----------------------------------------------------------------------------- parameters


def test_apply_parameters_sets_mass_cg_inertia():
    with jax.enable_x64(True):
        ac = jf.bourg()
        target_cg = np.asarray(ac.cg) + np.array([0.05, -0.01, 0.02])
        target_i = np.diag(np.asarray(ac.inertia)) * np.array([1.1, 0.95, 1.05])
        new = ft.apply_parameters(ac, {"mass": 1.02 * float(ac.mass), "cg_x": target_cg[0], "cg_y": target_cg[1],
                                       "cg_z": target_cg[2], "Ixx": target_i[0], "Iyy": target_i[1],
                                       "Izz": target_i[2], "thrust_scale": 1.25})
        np.testing.assert_allclose(float(new.mass), 1.02 * float(ac.mass), rtol=F64_SHORT_CHAIN)
        np.testing.assert_allclose(np.asarray(new.cg), target_cg, atol=F64_IDENTITY)
        np.testing.assert_allclose(np.diag(np.asarray(new.inertia)), target_i, rtol=F64_IDENTITY)
        # only the ballast element (the fuselage: drag only, no lift) moved; lifting elements stay put
        moved = np.any(np.asarray(new.element_position) != np.asarray(ac.element_position), axis=1)
        assert moved.tolist() == [n == "fuselage" for n in ac.element_names]
        # the propeller's thrust scales by the factor at every speed (power and static thrust together)
        for v in (0.0, 30.0, 60.0):
            np.testing.assert_allclose(float(thrust_force(new, 0.8, 1.0, v)), 1.25 * float(thrust_force(ac, 0.8, 1.0, v)),
                                       rtol=F64_IDENTITY)
        with pytest.raises(ft.FitError, match="cl_scale\\[nope\\]"):
            ft.apply_parameters(ac, {"cl_scale[nope]": 1.0})


def test_flown_dispersion_is_the_fitted_aircraft():
    """What the fit flies (the nominal aircraft and a ``Dispersion`` of the values,
    ``fit_parameters.flown_model``) is the aircraft ``apply_values`` builds from its
    elements (``with_mass_properties``): every free kind at once, CG moved by the
    drag-carrying ballast, diagonal inertia set, control gains and table breakpoints
    changed; the same step from several states and controls, to float64 round-off."""
    from jaxflight.core.dispersion import apply_dispersion
    from jaxflight.identification import fit_parameters as fp

    with jax.enable_x64(True):
        ac = jf.bourg()
        kinds = fp.parse_free("cl_scale,cd_scale,cl_offset,cd_offset,cl_table,incidence,control_gain,thrust,mass,cg,"
                              "inertia")
        blocks = fp.make_blocks(ac, kinds, "auto", {}, {}, ("neutral", "down"))
        rng = np.random.default_rng(3)
        values = {b.kind: jax.numpy.asarray(b.nominal + 0.3 * b.scale * rng.standard_normal(len(b.labels)))
                  for b in blocks}
        basis = {b.kind: jax.numpy.asarray(b.basis) for b in blocks if b.basis is not None}
        ballast = fp.ballast_index(ac)
        fitted = fp.apply_values(ac, values, basis, ballast)
        flown, dispersion = fp.flown_model(ac, values, basis, ballast)
        baked = apply_dispersion(flown, dispersion)
        np.testing.assert_allclose(float(baked.mass), float(fitted.mass), rtol=F64_IDENTITY)
        np.testing.assert_allclose(np.asarray(baked.inertia), np.asarray(fitted.inertia), rtol=F64_IDENTITY,
                                   atol=F64_IDENTITY * float(np.max(np.abs(fitted.inertia))))
        np.testing.assert_allclose(np.asarray(baked.r), np.asarray(fitted.r), rtol=0, atol=F64_IDENTITY)
        trim = jf.trim(ac, 45.0, 1000.0)
        for k, (d_elevator, d_aileron, d_flap) in enumerate([(0.0, 0.0, 0.0), (0.2, -0.3, 0.5), (-0.4, 0.6, 0.0)]):
            state = trim.state.replace(angular_velocity=trim.state.angular_velocity + 0.05 * k)
            c = trim.controls
            controls = c.replace(elevator=c.elevator + d_elevator, aileron=c.aileron + d_aileron, flap=c.flap + d_flap)
            want = jf.step(fitted, state, controls, 0.02)
            got = jf.step(flown, state, controls, 0.02, dispersion=dispersion)
            for name in ("position", "velocity", "quaternion", "angular_velocity"):
                np.testing.assert_allclose(np.asarray(getattr(got, name)), np.asarray(getattr(want, name)),
                                           rtol=F64_IDENTITY, atol=F64_IDENTITY, err_msg=name)
            # the step moved the state beyond round-off: the comparison sees the dispersion
            nominal = jf.step(ac, state, controls, 0.02)
            assert np.max(np.abs(np.asarray(nominal.angular_velocity) - np.asarray(want.angular_velocity))) > 1e-6


def test_groups_auto_and_bad_config():
    with jax.enable_x64(True):
        ac = jf.bourg()
        groups = ft.element_groups(ac)
        assert groups["aileron"] == (0, 3) and groups["flap"] == (1, 2) and groups["elevator"] == (4, 5)
        rec = rc.FlightRecord(time=np.arange(5) * 0.1, controls={c: np.zeros(5) for c in rc.CONTROL_CHANNELS},
                              outputs={"pitch": np.zeros(5)}, noise={"pitch": 0.01})
        with pytest.raises(ft.FitError, match="unknown free parameter 'wings'"):
            ft.fit(ac, rec, free="wings")
        with pytest.raises(ft.FitError, match="no element named 'tail'"):
            ft.fit(ac, rec, free="cl_scale", groups={"x": ["tail"]})
        with pytest.raises(ft.FitError, match="finisher"):
            ft.fit(ac, rec, free="mass", finisher="newton")


# ----------------------------------------------------------------------------- records


def _record(n=6, name="r"):
    t = np.arange(n) * 0.05
    return rc.FlightRecord(time=t, controls={c: np.full(n, 0.1) for c in rc.CONTROL_CHANNELS},
                           outputs={"airspeed": 40 + t, "pitch": 0.01 * t, "q": np.zeros(n)},
                           noise={"airspeed": 0.3, "pitch": 0.002, "q": 0.003}, name=name)


def test_records_roundtrip(tmp_path):
    recs = [_record(name="a"), _record(8, name="b")]
    loaded = rc.load_records(rc.save_records(tmp_path / "two.npz", recs))
    assert [r.name for r in loaded] == ["a", "b"]
    for r0, r1 in zip(recs, loaded):
        np.testing.assert_array_equal(r0.time, r1.time)
        for c in r0.outputs:
            np.testing.assert_array_equal(r0.outputs[c], r1.outputs[c])
            assert r0.noise[c] == r1.noise[c]
    one = rc.load_records(rc.save_records(tmp_path / "one.csv", recs[0]))[0]
    assert one.name == "a"
    np.testing.assert_array_equal(one.controls["elevator"], recs[0].controls["elevator"])
    np.testing.assert_array_equal(one.outputs["airspeed"], recs[0].outputs["airspeed"])
    single = rc.load_records(rc.save_records(tmp_path / "single.npz", recs[1]))[0]
    assert single.name == "b" and single.num_samples == 8


def _write_npz(path, **arrays):
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)
    return path


def _good_arrays(n=6):
    t = np.arange(n) * 0.05
    arrays = {"time": t, **{c: np.zeros(n) for c in rc.CONTROL_CHANNELS}, "pitch": np.zeros(n),
              "noise.pitch": np.float64(0.002)}
    return arrays


@pytest.mark.parametrize("change, channel, words", [
    (lambda a: a.update(pitch=np.r_[0.0, np.nan, 0, 0, 0, 0]), "pitch", "not finite"),
    (lambda a: a.update(pitch=np.zeros((6, 2))), "pitch", "1-D"),
    (lambda a: a.update(elevator=np.zeros(5)), "elevator", "has 5 samples"),
    (lambda a: a.update(time=np.array([0, 0.05, 0.1, 0.1, 0.2, 0.25])), "time", "strictly increasing"),
    (lambda a: a.update(time=np.array([0, 0.05, 0.1, 0.16, 0.2, 0.25])), "time", "uniformly sampled"),
    (lambda a: a.pop("rudder"), "rudder", "missing control"),
    (lambda a: a.pop("noise.pitch"), "pitch", "no noise level"),
    (lambda a: a.update({"noise.pitch": np.float64(-1.0)}), "pitch", "> 0"),
    (lambda a: a.update(speed=np.zeros(6)), "speed", "unknown channel"),
    (lambda a: a.pop("time"), "time", "missing"),
    (lambda a: a.update(q=np.array(["a"] * 6)), "q", "must hold numbers"),
])
def test_bad_npz_records_name_file_and_channel(tmp_path, change, channel, words):
    arrays = _good_arrays()
    change(arrays)
    path = _write_npz(tmp_path / "bad.npz", **arrays)
    with pytest.raises(rc.RecordFileError) as err:
        rc.load_records(path)
    msg = str(err.value)
    assert str(path) in msg and f"'{channel}'" in msg and words in msg, msg


def test_pickled_npz_is_refused(tmp_path):
    arrays = _good_arrays()
    arrays["pitch"] = np.array([object()] * 6, dtype=object)
    path = _write_npz(tmp_path / "obj.npz", **arrays)
    with pytest.raises(rc.RecordFileError, match="pickle"):
        rc.load_records(path)


def test_bad_csv_records(tmp_path):
    good = "# noise: pitch=0.002\ntime,throttle,aileron,elevator,rudder,pitch\n"
    rows = "".join(f"{0.1 * i},0,0,0,0,{0.01 * i}\n" for i in range(4))
    (tmp_path / "ok.csv").write_text(good + rows)
    assert rc.load_records(tmp_path / "ok.csv")[0].num_samples == 4  # flap may be omitted
    (tmp_path / "nan.csv").write_text(good + rows + "0.4,0,0,0,0,nan\n")
    with pytest.raises(rc.RecordFileError, match=r"nan.csv: channel 'pitch': not finite .* sample 4"):
        rc.load_records(tmp_path / "nan.csv")
    (tmp_path / "text.csv").write_text(good + rows + "0.4,0,0,x,0,0\n")
    with pytest.raises(rc.RecordFileError, match=r"channel 'elevator': data row 5"):
        rc.load_records(tmp_path / "text.csv")
    (tmp_path / "nonoise.csv").write_text("time,throttle,aileron,elevator,rudder,pitch\n" + rows)
    with pytest.raises(rc.RecordFileError, match=r"channel 'pitch': no noise level"):
        rc.load_records(tmp_path / "nonoise.csv")
    with pytest.raises(FileNotFoundError):
        rc.load_records(tmp_path / "missing.npz")


# ----------------------------------------------------------------------------- manoeuvres and trim


def test_input_signals():
    t = np.arange(0, 4, 0.1)
    d = mn.doublet(t, start=1.0, width=0.5, amplitude=0.2)
    assert d[t < 0.95].max() == 0 and np.all(d[(t > 1.01) & (t < 1.45)] == 0.2)
    assert np.all(d[(t > 1.51) & (t < 1.95)] == -0.2) and np.all(d[t > 2.01] == 0)
    s = mn.three_two_one_one(t, start=0.5, unit=0.3, amplitude=1.0)
    expected = np.select([(t >= 0.5) & (t < 1.4), (t >= 1.4) & (t < 2.0), (t >= 2.0) & (t < 2.3),
                          (t >= 2.3) & (t < 2.6)], [1.0, -1.0, 1.0, -1.0], 0.0)
    np.testing.assert_array_equal(s[np.abs(t - np.round(t / 0.3) * 0.3) > 1e-6],
                                  expected[np.abs(t - np.round(t / 0.3) * 0.3) > 1e-6])
    assert math.isclose(np.sum(s) * 0.1, 0.3, abs_tol=0.11)  # 3 - 2 + 1 - 1 units


#: noise of the "noise-free" records below (a FlightRecord states a positive noise per channel)
TINY_NOISE = 1e-9
PREDICTION_TOL = FIT_PREDICTION_ATOL


def test_fit_predictions_are_the_measurement_model(synthetic):
    """The fit's own simulation of a record (its accelerometers read each sample's first step's
    loads, kept from the rollout) reproduces ``records.simulate_record`` (``measure`` computing
    the loads itself) on noise-free records of the nominal aircraft, started from the measured
    segment states."""
    ac, _, _, _ = synthetic
    with jax.enable_x64(True):
        trim = jf.trim(ac, 45.0, 1000.0)
        ms = mn.identification_set(trim, duration=4.0, dt=0.05)[:2]
        recs = [rc.simulate_record(ac, m.state, m.controls, m.dt, channels=CHANNELS, substeps=2, integrator="euler",
                                   noise={c: TINY_NOISE for c in CHANNELS}, name=m.name) for m in ms]
        res = ft.fit(ac, recs, free="mass", adam_steps=0, state_steps=0, finisher="none", progress=False)
    for rec, pred in zip(recs, res.predictions):
        for c in CHANNELS:
            scale = max(1.0, float(np.max(np.abs(rec.outputs[c]))))
            np.testing.assert_allclose(pred[c], rec.outputs[c], rtol=0, atol=PREDICTION_TOL * scale, err_msg=c)


def test_trim_and_manoeuvre(synthetic):
    _, truth, _, _ = synthetic
    with jax.enable_x64(True):
        trim = jf.trim(truth, 45.0, 1000.0)
        assert float(np.max(np.abs(trim.residual))) < 1e-10
        ld = jf.loads(truth, trim.state, trim.controls)
        assert np.all(np.abs(np.asarray(ld.force)) < 1e-6 * float(truth.mass) * 9.8)
        m = mn.manoeuvre(trim, "aileron", "doublet", amplitude=0.3, duration=4.0, dt=0.05)
        assert m.controls.shape == (81, 5) and m.time[-1] == pytest.approx(4.0)
        np.testing.assert_allclose(m.controls[:, 0], float(trim.controls.throttle))
        assert m.controls[:, 1].max() == pytest.approx(0.3) and m.controls[:, 1].min() == pytest.approx(-0.3)


def test_measure_conventions():
    """Aerospace meanings of the outputs: nose-up pitch rate is +q; trimmed flight reads g upwards."""
    with jax.enable_x64(True):
        ac = jf.bourg()
        s = jf.initial_state(altitude=500.0, airspeed=40.0, pitch=0.05, angular_velocity=(0.1, -0.2, -0.3))
        y = dict(zip(("pitch", "alpha", "p", "q", "r", "altitude", "airspeed"),
                     np.asarray(rc.measure(ac, s, jf.Controls(), ("pitch", "alpha", "p", "q", "r", "altitude",
                                                                    "airspeed")))))
        assert y["pitch"] == pytest.approx(0.05) and y["alpha"] == pytest.approx(0.05)
        # body y is port: -0.2 about +y (port) is nose up; body z is up: -0.3 about +z is nose right
        assert (y["p"], y["q"], y["r"]) == pytest.approx((0.1, 0.2, 0.3))
        assert y["altitude"] == 500.0 and y["airspeed"] == pytest.approx(40.0)
        trim = jf.trim(ac, 45.0, 1000.0)
        ax, az = np.asarray(rc.measure(ac, trim.state, trim.controls, ("ax", "az")))
        theta = float(trim.pitch)
        assert (ax, az) == pytest.approx((9.80665 * math.sin(theta), -9.80665 * math.cos(theta)), rel=F64_CLOSED_FORM)


# ----------------------------------------------------------------------------- writer


@pytest.mark.parametrize("variant", ["default", "seed"])
def test_write_aircraft_roundtrip(tmp_path, variant):
    with jax.enable_x64(True):
        ac = jf.bourg(variant)
        back = jf.load_aircraft(write_aircraft(ac, tmp_path / "a.toml"))
        for a, b in zip(jax.tree_util.tree_leaves(ac), jax.tree_util.tree_leaves(back)):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=F64_REORDERED, atol=F64_REORDERED)
        assert back.element_names == ac.element_names
        # a drag-only element and a renamed aircraft survive too
        drag = ac.replace(tables=ac.tables.replace(cd=ac.tables.cd.at[7].set(0.3)))
        text = aircraft_to_toml(drag, name="with drag")
        assert "drag_coefficient = 0.3" in text and 'name = "with drag"' in text


# ----------------------------------------------------------------------------- command line


def test_cli_fit_end_to_end(synthetic, tmp_path, capsys):
    """``jaxflight fit`` on saved records: table printed, aircraft file, JSON and PNGs written."""
    from jaxflight.cli import main

    _, _, truth_p, make = synthetic
    with jax.enable_x64(True):
        path = rc.save_records(tmp_path / "records.npz", make(3))
    out = tmp_path / "fitted.toml"
    code = main(["fit", str(path), "--free", FREE, "--groups", "demo", "--prior", "cd_scale=0.2", "--adam-steps",
                 "10", "--finish-steps", "40", "--no-progress", "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0 and "cl_scale[wing]" in text and "chi2" in text
    with jax.enable_x64(True):
        fitted = jf.load_aircraft(out)
    summary = json.loads((tmp_path / "fitted_fit.json").read_text())
    # the written aircraft carries the fitted mass, which is consistent with the truth within the
    # reported uncertainty and closer to it than the nominal
    assert float(fitted.mass) == pytest.approx(summary["params"]["mass"], rel=F64_IDENTITY)
    assert abs(summary["params"]["mass"] - truth_p["mass"]) < 4.0 * summary["std"]["mass"]
    assert abs(summary["params"]["mass"] - truth_p["mass"]) < abs(summary["nominal"]["mass"] - truth_p["mass"])
    for suffix in ("_fit.json", "_loss.png", "_residuals_elevator_3211.png", "_residuals_throttle_doublet.png"):
        assert (tmp_path / f"fitted{suffix}").stat().st_size > 0


def test_cli_fit_errors(tmp_path, capsys):
    from jaxflight.cli import main

    assert main(["fit"]) == 2
    assert "give one or more record files" in capsys.readouterr().err
    bad = _write_npz(tmp_path / "bad.npz", **{**_good_arrays(), "pitch": np.r_[0.0, np.nan, 0, 0, 0, 0]})
    assert main(["fit", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "bad.npz" in err and "'pitch'" in err and "not finite" in err
