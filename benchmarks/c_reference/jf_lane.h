/* The Monte Carlo lane of jaxflight.montecarlo (LaneModel.step, the default scenario's physics) in C.
 *
 * Included by jf_ref.c after jf_model.h and jf_turb.h, same REAL / SFX / libm macros. Per step k
 * of each lane (jaxflight.core.stepping.one_step, t = k dt):
 *   1. wind: steady + 1-cosine gust (wind.one_minus_cosine) along a fixed world direction, plus
 *      the Dryden turbulence (jf_turb.h) advanced one exact step at the airspeed relative to
 *      steady + gust and the height above ground, rotated body -> world;
 *   2. the PID autopilot (control.autopilot.autopilot: pitch / altitude with integral and climb
 *      damping, airspeed with integral, wings level, yaw damper; limits; conditional anti-windup)
 *      fed with |v - wind|, the attitude and the body rates;
 *   3. the dispersed derivative (DERIV_MC: per-lane controls, mass / inertia / CG / thrust,
 *      C_L / C_D scales and offsets with the lifting line they imply, incidence offsets, ISA
 *      temperature offset) and one explicit Euler step, the quaternion renormalised;
 *   4. the event monitor (ground, stall, load factor) on the state at the start of the step and
 *      its loads: event bits, the first step of each; a lane with a "stop" event keeps its state.
 * Not here: the per-record finiteness guard (the nonfinite event), statistics and outputs.
 *
 * Switches (run time, one branch per step outside the per-lane loops; for the per-feature cost
 * benchmark, benchmarks/feature_costs.py): MC_GUST and MC_TURB off skip the gust's and the
 * turbulence's loops; the ablate word's bit 1 replaces step 2 by a rate damper about the trim
 * feed-forward (throttle trim - 0.01 p, elevator trim + 0.05 omega_y, aileron -0.05 p, rudder
 * 0.05 omega_z: per-lane controls that change every step, as benchmarks/core_overhead.py's
 * bare_step_controls), bit 2 drops step 4's monitor (every lane integrates).
 *
 * Inputs (jf_mc_rollout_*): mc (double constants, layout MC_* below), lane rows (LR_* rows of n
 * REAL), y (13 rows of n, in/out), aux (7 rows of n: Dryden state u v1 v2 w1 w2, the altitude
 * and airspeed integrals; in/out), words (2 rows of n uint32: turbulence key words), events (n
 * int32, in/out), first (4 rows of n int32: ground, stall, load factor, nonfinite; in/out).
 */

#define MC_PREPARE CAT(mc_prepare, SFX)
#define MC_ROLLOUT CAT(jf_mc_rollout, SFX)

/* mc[] layout */
#define MC_DT 0
#define MC_GROUND 1
#define MC_NZ_MIN 2
#define MC_NZ_MAX 3
#define MC_STOP 4
#define MC_ENABLED 5      /* event bits that are monitored */
#define MC_GUST_DIR 6     /* 3 */
#define MC_GUST 9         /* 1: gust on */
#define MC_TURB 10        /* 1: turbulence on */
#define MC_TP 11          /* 25: jf_turb.h constants */
#define MC_GAINS 36       /* 18: AutopilotGains in field order */
#define MC_NEL 54
#define MC_EL 55          /* then 5 E: coef_mask, inc_mask, stall_check, stall_lo, stall_hi (rows of E), */
                          /* then one "ablate" word (bit 0: no anti-windup, for tests; bit 1: a rate */
                          /* damper instead of the autopilot; bit 2: no events): 0 normally */
/* lane rows */
#define LR_MASS 0
#define LR_INERTIA 1
#define LR_THRUST 2
#define LR_CG 3           /* 3 */
#define LR_DTEMP 6
#define LR_STEADY 7       /* 3 */
#define LR_GUST_AMP 10
#define LR_GUST_START 11
#define LR_GUST_DUR 12
#define LR_TURB_SCALE 13
#define LR_ALT 14
#define LR_SPEED 15
#define LR_HEADING 16
#define LR_EL 17          /* then 5 E rows: cl_scale, cl_offset, cd_scale, cd_offset, incidence offset */

/* The Monte Carlo fields of PREP (after PREPARE_LANES): masks, stall watch, lifting-line inputs. */
static void MC_PREPARE(const double *p, const double *mc, PREP *m)
{
    PREPARE_LANES(p, m);
    int n_el = (int)mc[MC_NEL], kmax = (int)p[1], n_all = (int)p[0];
    const double *el = p + 24 + 4 * JF_ISA_LAYERS + 10;
    int stride = JF_EL_HEADER + 7 * kmax;
    for (int e = 0; e < m->n_el && e < n_el; e++, el += stride) {
        m->coef_mask[e] = mc[MC_EL + e] > 0.5;
        m->inc_mask[e] = mc[MC_EL + n_el + e] > 0.5;
        m->stall_check[e] = mc[MC_EL + 2 * n_el + e] > 0.5;
        m->stall_lo[e] = (REAL)mc[MC_EL + 3 * n_el + e];
        m->stall_hi[e] = (REAL)mc[MC_EL + 4 * n_el + e];
        int nk = (int)el[19];
        const double *kn = el + JF_EL_HEADER, *cl = kn + kmax;
        double x_ref = el[23];
        /* raw neutral slope on the segment starting at or before x_ref, as tables.lifting_line_row */
        int seg = 0;
        for (int k = 0; k < nk - 1; k++)
            if (x_ref >= kn[k]) seg = k;
        m->a0raw[e] = (REAL)((cl[seg + 1] - cl[seg]) / (kn[seg + 1] - kn[seg]));
        m->xref[e] = (REAL)x_ref;
        /* the rows' ramp sums at x_ref (unclipped, as _ramp_sum) */
        double at[3];
        for (int r = 0; r < 3; r++) {
            const double *row = cl + r * kmax;
            double v = row[0], prev = 0.0;
            for (int k = 0; k < nk - 1; k++) {
                double sl = (row[k + 1] - row[k]) / (kn[k + 1] - kn[k]);
                v += (sl - prev) * (x_ref - kn[k] > 0 ? x_ref - kn[k] : 0);
                prev = sl;
            }
            at[r] = v;
        }
        m->clref[e][0] = (REAL)at[0];
        m->clref[e][1] = (REAL)(at[1] - at[0]);
        m->clref[e][2] = (REAL)(at[2] - at[0]);
    }
    (void)n_all;
}

void MC_ROLLOUT(const double *params, const double *mc, const REAL *lane, REAL *state, REAL *aux,
                const uint32_t *words, int32_t *events, int32_t *first, long n, long k0, long steps)
{
    static PREP m; /* large; filled once per call before the parallel region */
    TURB tb;
    MC_PREPARE(params, mc, &m);
    TURB_PREPARE(mc + MC_TP, &tb);
    const int n_el = m.n_el;
    const REAL dt = (REAL)mc[MC_DT], ground = (REAL)mc[MC_GROUND];
    const REAL nz_min = (REAL)mc[MC_NZ_MIN], nz_max = (REAL)mc[MC_NZ_MAX];
    const int stop = (int)mc[MC_STOP], enabled = (int)mc[MC_ENABLED];
    const REAL gdx = (REAL)mc[MC_GUST_DIR], gdy = (REAL)mc[MC_GUST_DIR + 1], gdz = (REAL)mc[MC_GUST_DIR + 2];
    const int gust_on = mc[MC_GUST] > 0.5, turb_on = mc[MC_TURB] > 0.5;
    const double *gn = mc + MC_GAINS;
    const REAL trim_thr = (REAL)gn[0], trim_elev = (REAL)gn[1], trim_pitch = (REAL)gn[2], k_alt = (REAL)gn[3];
    const REAL ki_alt = (REAL)gn[4], k_climb = (REAL)gn[5], max_pitch = (REAL)gn[6], k_pitch = (REAL)gn[7];
    const REAL k_q = (REAL)gn[8], k_v = (REAL)gn[9], ki_v = (REAL)gn[10], k_roll = (REAL)gn[11];
    const REAL k_p = (REAL)gn[12], k_head = (REAL)gn[13], max_roll = (REAL)gn[14], k_r = (REAL)gn[15];
    const REAL max_ai = (REAL)gn[16], max_vi = (REAL)gn[17];
    const int ablate = (int)mc[MC_EL + 5 * (int)mc[MC_NEL]];
    const int windup = (ablate & 1) != 0;   /* test ablation: integrate when saturated */
    const int damper = (ablate & 2) != 0;   /* feature costs: a rate damper instead of the autopilot */
    const int no_events = (ablate & 4) != 0; /* feature costs: no monitor */
    const REAL two_pi = (REAL)(2.0 * 3.14159265358979323846), pi = (REAL)3.14159265358979323846;
    long nblocks = (n + BLOCK - 1) / BLOCK;
    int threads = omp_get_max_threads();
    threads = nblocks < threads ? (int)nblocks : threads;
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads)
    for (long b = 0; b < nblocks; b++) {
        MCB L;
        REAL y[13][BLOCK], k1[13][BLOCK], u[5][BLOCK], ts[5][BLOCK], nz5[5][BLOCK], par[4][BLOCK], g[3][BLOCK];
        REAL steady[3][BLOCK], gust[3][BLOCK], ai[BLOCK], vi[BLOCK], tgt[3][BLOCK], hag[BLOCK], vrel[BLOCK];
        REAL ev[BLOCK], fst[4][BLOCK], tsc[BLOCK];
        long i0 = b * BLOCK;
        int nb = (int)(n - i0 < BLOCK ? n - i0 : BLOCK);
        for (int j = 0; j < 13; j++)
            for (int i = 0; i < nb; i++) y[j][i] = state[j * n + i0 + i];
        for (int j = 0; j < 5; j++)
            for (int i = 0; i < nb; i++) ts[j][i] = aux[j * n + i0 + i];
#define ROW(r) (lane + (long)(r) * n + i0)
        for (int i = 0; i < nb; i++) {
            ai[i] = aux[5 * n + i0 + i];
            vi[i] = aux[6 * n + i0 + i];
            L.mass_s[i] = ROW(LR_MASS)[i]; L.inertia_s[i] = ROW(LR_INERTIA)[i]; L.thrust_s[i] = ROW(LR_THRUST)[i];
            L.dtemp[i] = ROW(LR_DTEMP)[i];
            tsc[i] = ROW(LR_TURB_SCALE)[i];
            ev[i] = (REAL)events[i0 + i];
            for (int j = 0; j < 3; j++) {
                L.cg[j][i] = ROW(LR_CG + j)[i];
                steady[j][i] = ROW(LR_STEADY + j)[i];
                tgt[j][i] = ROW(LR_ALT + j)[i];
                gust[j][i] = ROW(LR_GUST_AMP + j)[i];
            }
            for (int j = 0; j < 4; j++) fst[j][i] = (REAL)first[j * n + i0 + i];
            for (int e = 0; e < n_el; e++) {
                L.cl_s[e][i] = ROW(LR_EL + e)[i];
                L.cl_o[e][i] = ROW(LR_EL + n_el + e)[i];
                L.cd_s[e][i] = ROW(LR_EL + 2 * n_el + e)[i];
                L.cd_o[e][i] = ROW(LR_EL + 3 * n_el + e)[i];
                L.inc[e][i] = ROW(LR_EL + 4 * n_el + e)[i];
            }
        }
#undef ROW
        for (long k = k0; k < k0 + steps; k++) {
            const REAL t = (REAL)k * dt;
            /* 1. wind: steady + gust along its direction, then the turbulence */
            if (gust_on) {
                FOR_LANES { /* libm */
                    REAL ph = (t - gust[1][i]) / gust[2][i];
                    int inside = (ph >= 0) & (ph <= 1);
                    REAL pc = ph < 0 ? 0 : ph > 1 ? 1 : ph;
                    REAL gm = (REAL)0.5 * gust[0][i] * (1 - COS(two_pi * pc));
                    gm = inside ? gm : 0;
                    L.wind[0][i] = steady[0][i] + gm * gdx;
                    L.wind[1][i] = steady[1][i] + gm * gdy;
                    L.wind[2][i] = steady[2][i] + gm * gdz;
                }
            }
            FOR_LANES { /* without the gust: the steady wind alone */
                REAL wx = gust_on ? L.wind[0][i] : steady[0][i], wy = gust_on ? L.wind[1][i] : steady[1][i];
                REAL wz = gust_on ? L.wind[2][i] : steady[2][i];
                L.wind[0][i] = wx; L.wind[1][i] = wy; L.wind[2][i] = wz;
                REAL ax = y[3][i] - wx, ay = y[4][i] - wy, az = y[5][i] - wz;
                REAL v2 = ax * ax + ay * ay + az * az;
                REAL sp = SQRT(v2 > 0 ? v2 : 1);
                vrel[i] = v2 > 0 ? sp : 0;
                hag[i] = y[2][i] - ground;
            }
            if (turb_on) {
                TURB_PARAMS(&tb, hag, tsc, par, nb);
                TURB_NOISE(words + i0, words + n + i0, (uint32_t)k, nz5, nb);
                TURB_STEP(ts, (const REAL (*)[BLOCK])nz5, vrel, (const REAL (*)[BLOCK])par, dt, nb);
                TURB_OUTPUT((const REAL (*)[BLOCK])ts, (const REAL (*)[BLOCK])par, g, nb);
                FOR_LANES { /* body -> world: v + 2 w (u x v) + 2 u x (u x v), as vecmath.quat_rotate */
                    REAL qw = y[6][i], qx = y[7][i], qy = y[8][i], qz = y[9][i];
                    REAL vx = g[0][i], vy = g[1][i], vz = g[2][i];
                    REAL tx = 2 * (qy * vz - qz * vy), ty = 2 * (qz * vx - qx * vz), tz = 2 * (qx * vy - qy * vx);
                    L.wind[0][i] += vx + qw * tx + (qy * tz - qz * ty);
                    L.wind[1][i] += vy + qw * ty + (qz * tx - qx * tz);
                    L.wind[2][i] += vz + qw * tz + (qx * ty - qy * tx);
                }
            }
            if (damper) {
                /* 2'. a rate damper about the trim instead of the autopilot (per-lane controls, every step) */
                FOR_LANES {
                    u[0][i] = trim_thr - (REAL)0.01 * y[10][i]; u[1][i] = (REAL)-0.05 * y[10][i];
                    u[2][i] = trim_elev + (REAL)0.05 * y[11][i]; u[3][i] = (REAL)0.05 * y[12][i]; u[4][i] = 0;
                }
            } else {
            /* 2. the autopilot (control.autopilot.autopilot_from_flat) */
            FOR_LANES { /* libm */
                REAL ax = y[3][i] - L.wind[0][i], ay = y[4][i] - L.wind[1][i], az = y[5][i] - L.wind[2][i];
                REAL v2 = ax * ax + ay * ay + az * az;
                REAL speed = SQRT(v2 > 0 ? v2 : 1);
                speed = v2 > 0 ? speed : 0;
                REAL qw = y[6][i], qx = y[7][i], qy = y[8][i], qz = y[9][i];
                REAL r20 = 2 * (qx * qz - qw * qy);
                r20 = r20 < -1 ? -1 : r20 > 1 ? 1 : r20;
                REAL r21 = 2 * (qy * qz + qw * qx), r22 = 1 - 2 * (qx * qx + qy * qy);
                REAL c2 = 1 - r20 * r20;
                REAL cth = SQRT(c2 > 0 ? c2 : 1);
                cth = c2 > 0 ? cth : 0;
                REAL pitch = ATAN2(r20, cth), roll = ATAN2(r21, r22);
                REAL heading = 0;
                if (k_head != 0) {
                    REAL r10 = 2 * (qx * qy + qw * qz), r00 = 1 - 2 * (qy * qy + qz * qz);
                    heading = ATAN2(-r10, r00);
                }
                REAL p = y[10][i], q = -y[11][i], r = -y[12][i];
                REAL e_h = tgt[0][i] - y[2][i];
                REAL pc = k_alt * e_h + ki_alt * ai[i] - k_climb * y[5][i];
                pc = pc < -max_pitch ? -max_pitch : pc > max_pitch ? max_pitch : pc;
                REAL theta_cmd = trim_pitch + pc;
                REAL elev_raw = trim_elev - k_pitch * (theta_cmd - pitch) + k_q * q;
                REAL elev = elev_raw < -1 ? -1 : elev_raw > 1 ? 1 : elev_raw;
                REAL e_v = tgt[1][i] - speed;
                REAL thr_raw = trim_thr + k_v * e_v + ki_v * vi[i];
                REAL thr = thr_raw < 0 ? 0 : thr_raw > 1 ? 1 : thr_raw;
                REAL dpsi = tgt[2][i] - heading + pi;
                dpsi = dpsi - two_pi * FLOOR(dpsi / two_pi) - pi;
                REAL phi = k_head * dpsi;
                phi = phi < -max_roll ? -max_roll : phi > max_roll ? max_roll : phi;
                REAL ail = k_roll * (phi - roll) - k_p * p;
                ail = ail < -1 ? -1 : ail > 1 ? 1 : ail;
                REAL rud = -k_r * r;
                rud = rud < -1 ? -1 : rud > 1 ? 1 : rud;
                int pitch_sat = (((elev_raw <= -1) & (e_h > 0)) | ((elev_raw >= 1) & (e_h < 0))) & !windup;
                int thr_sat = (((thr_raw >= 1) & (e_v > 0)) | ((thr_raw <= 0) & (e_v < 0))) & !windup;
                REAL na = ai[i] + (pitch_sat ? 0 : e_h * dt), nv = vi[i] + (thr_sat ? 0 : e_v * dt);
                ai[i] = na < -max_ai ? -max_ai : na > max_ai ? max_ai : na;
                vi[i] = nv < -max_vi ? -max_vi : nv > max_vi ? max_vi : nv;
                u[0][i] = thr; u[1][i] = ail; u[2][i] = elev; u[3][i] = rud; u[4][i] = 0;
            }
            }
            /* 3. the dispersed derivative at the start of the step, one Euler step */
            DERIV_MC(&m, (const REAL (*)[BLOCK])u, y, k1, nb, &L);
            if (no_events) {
            /* 4'. no monitor: every lane integrates */
            FOR_LANES {
                for (int j = 0; j < 13; j++) y[j][i] += dt * k1[j][i];
                REAL qw = y[6][i], qx = y[7][i], qy = y[8][i], qz = y[9][i];
                REAL inv = 1 / SQRT(qw * qw + qx * qx + qy * qy + qz * qz);
                y[6][i] = qw * inv; y[7][i] = qx * inv; y[8][i] = qy * inv; y[9][i] = qz * inv;
            }
            } else {
            /* 4. events on the start-of-step state and loads; a stopped lane holds its state */
            FOR_LANES {
                int bits = (int)ev[i], fresh = 0;
                fresh |= (enabled & 1) && y[2][i] < ground ? 1 : 0;
                fresh |= (enabled & 2) && L.stall[i] > 0 ? 2 : 0;
                fresh |= (enabled & 4) && (L.nz[i] > nz_max || L.nz[i] < nz_min) ? 4 : 0;
                for (int j = 0; j < 3; j++)
                    fst[j][i] = (fst[j][i] < 0 && (fresh & (1 << j))) ? (REAL)k : fst[j][i];
                bits |= fresh;
                ev[i] = (REAL)bits;
                REAL hold = (bits & stop) ? 0 : 1;
                for (int j = 0; j < 13; j++) y[j][i] += hold * dt * k1[j][i];
                REAL qw = y[6][i], qx = y[7][i], qy = y[8][i], qz = y[9][i];
                REAL inv = 1 / SQRT(qw * qw + qx * qx + qy * qy + qz * qz);
                y[6][i] = qw * inv; y[7][i] = qx * inv; y[8][i] = qy * inv; y[9][i] = qz * inv;
            }
            }
        }
        for (int j = 0; j < 13; j++)
            for (int i = 0; i < nb; i++) state[j * n + i0 + i] = y[j][i];
        for (int j = 0; j < 5; j++)
            for (int i = 0; i < nb; i++) aux[j * n + i0 + i] = ts[j][i];
        for (int i = 0; i < nb; i++) {
            aux[5 * n + i0 + i] = ai[i];
            aux[6 * n + i0 + i] = vi[i];
            events[i0 + i] = (int32_t)ev[i];
            for (int j = 0; j < 4; j++) first[j * n + i0 + i] = (int32_t)fst[j][i];
        }
    }
}

#undef MC_PREPARE
#undef MC_ROLLOUT
