/* jaxflight's flight model in plain C: one block of lanes, one floating-point type.
 *
 * Included twice by jf_ref.c, with REAL = float / double and SFX = f32 / f64.
 * The model is the one of benchmarks/numpy_reference.py (which is checked against
 * jaxflight in float64 by tests/test_numpy_reference.py), written here from it:
 *   - per element: local air velocity v + omega x r; angle of attack
 *     atan2(-v.n, v.c) [deg] (or the seed's asin(-v.n / |v|) = atan2(-v.n, sqrt(v.v - (v.n)^2)));
 *     on a finite wing (aspect ratio > 0) the table is read at alpha0 + k (alpha - alpha0),
 *     k = 1 / (1 + a0 / (pi e AR)), and C_D gains C_L^2 / (pi e AR) (lifting line);
 *     C_L, C_D from the element's piecewise-linear table
 *     (a + b x + sum_k c_k max(x - x_k, 0) over the clipped angle, the flap's
 *     down/up rows blended in by the deflection; symmetric tables odd in C_L),
 *     blended into a flat plate past the table's ends with a smoothstep weight
 *     (or the seed's cliff); drag along -v, lift along n - (n.d) d, 0.5 rho V^2 S C;
 *   - thrust (rho / rho_SL)^lapse [throttle T_max + throttle^gamma T_s (1 + (u / V0)^n)^(-1/n)]
 *     along body +x (the second term a propeller, u = max(body-x airspeed, 0), V0 = eta P / T_s);
 *   - ISA density (US 1976, five layers, geopotential altitude);
 *   - gravity; quaternion (w, x, y, z) body -> world 6-DOF rigid body;
 *   - explicit Euler or classical RK4, the quaternion renormalised after each step.
 * Controls are one set shared by all lanes (so each element's normal, chord and
 * blended table are computed once per call, as jaxflight's benchmark bakes them
 * in as constants). No stall flags or health checks (jaxflight computes both).
 *
 * Loops run over a block of BLOCK lanes held in structure-of-arrays buffers, one
 * simple loop per stage, so that gcc vectorises each of them; the loops that call
 * libm (atan2, exp, log) vectorise through glibc's libmvec: jf_ref.c declares the vector
 * variants that glibc's own headers declare only under -ffast-math. Every FOR_LANES loop must
 * vectorise on AVX2 and on AVX-512 (c_ref.vector_report reads gcc's -fopt-info-vec report, and the
 * gate refuses a reference with a scalar one): no branches around a division, square root or
 * libm call (compute on a safe argument, then select), no loads from *m inside a select.
 */

#define CAT2(a, b) a##_##b
#define CAT(a, b) CAT2(a, b)
#define PREP CAT(prep, SFX)
#define DERIV CAT(deriv, SFX)
#define STEP_BLOCK CAT(step_block, SFX)
#define PREPARE CAT(prepare, SFX)
#define ROLLOUT CAT(jf_rollout, SFX)
#define DERIV_IMPL CAT(deriv_impl, SFX)
#define DERIV_LANES CAT(deriv_lanes, SFX)
#define DERIV_ANY CAT(deriv_any, SFX)
#define PREPARE_LANES CAT(prepare_lanes, SFX)
#define ROLLOUT_LANES CAT(jf_rollout_lanes, SFX)
#define MCB CAT(mcb, SFX)
#define DERIV_MC CAT(deriv_mc, SFX)

typedef struct {
    int n_el;                  /* elements with area > 0 */
    REAL mass, thrust, gravity;
    REAL inertia[9], inertia_inv[9];
    REAL isa_base[JF_ISA_LAYERS], isa_t[JF_ISA_LAYERS], isa_p[JF_ISA_LAYERS], isa_lapse[JF_ISA_LAYERS];
    REAL isa_g_inv_lapse[JF_ISA_LAYERS], isa_iso[JF_ISA_LAYERS]; /* -g/(R L) (0 if L = 0), 1 if L = 0 */
    REAL isa_g_over_r, isa_gas, earth_radius, rho_sl, thrust_lapse;
    REAL prop_thrust, prop_inv_v0, prop_n; /* throttle^gamma T_s, T_s / (eta P), n; prop_thrust 0: none */
    int seed_angle;
    REAL r[JF_MAX_EL][3], n[JF_MAX_EL][3], c[JF_MAX_EL][3], area[JF_MAX_EL];
    int symmetric[JF_MAX_EL], seed_cliff[JF_MAX_EL], nk[JF_MAX_EL];
    REAL lo[JF_MAX_EL], hi[JF_MAX_EL], cd90[JF_MAX_EL], cd0p[JF_MAX_EL], inv_blend[JF_MAX_EL];
    REAL omk[JF_MAX_EL], alpha0[JF_MAX_EL], induced[JF_MAX_EL]; /* lifting line: 1 - k, alpha0 [deg], 1/(pi e AR) */
    REAL knot[JF_MAX_EL][JF_MAX_K];
    REAL cl0[JF_MAX_EL], cd0[JF_MAX_EL];               /* values at the first knot */
    REAL dcl[JF_MAX_EL][JF_MAX_K], dcd[JF_MAX_EL][JF_MAX_K]; /* slope changes at knots 0..K-2 */
    /* per-lane controls (PREPARE_LANES; the fields above then hold the neutral controls' values) */
    REAL max_thrust, static_thrust, throttle_exponent;
    int turns[JF_MAX_EL], blends[JF_MAX_EL];   /* any incidence / deflection mix */
    REAL imix[JF_MAX_EL][4], dmix[JF_MAX_EL][4];
    REAL cl0_d[JF_MAX_EL][2], cd0_d[JF_MAX_EL][2], alpha0_d[JF_MAX_EL][2]; /* down - neutral, up - neutral */
    REAL dcl_d[JF_MAX_EL][2][JF_MAX_K], dcd_d[JF_MAX_EL][2][JF_MAX_K];
    /* Monte Carlo lanes (jf_lane.h's PREPARE_MC): which elements are dispersed, stall watch, and the
     * lifting line's raw inputs (a lane's C_L scale changes its slope a0 and zero-lift angle) */
    int coef_mask[JF_MAX_EL], inc_mask[JF_MAX_EL], stall_check[JF_MAX_EL];
    REAL stall_lo[JF_MAX_EL], stall_hi[JF_MAX_EL];
    REAL a0raw[JF_MAX_EL], xref[JF_MAX_EL], clref[JF_MAX_EL][3]; /* neutral, down - neutral, up - neutral */
} PREP;

/* Per-block inputs and outputs of a Monte Carlo lane's derivative (DERIV_MC). */
typedef struct {
    REAL wind[3][BLOCK];                       /* world air velocity [m/s] */
    REAL dtemp[BLOCK];                         /* ISA temperature offset [K] */
    REAL mass_s[BLOCK], inertia_s[BLOCK], thrust_s[BLOCK], cg[3][BLOCK];
    REAL cl_s[JF_MAX_EL][BLOCK], cl_o[JF_MAX_EL][BLOCK], cd_s[JF_MAX_EL][BLOCK], cd_o[JF_MAX_EL][BLOCK];
    REAL inc[JF_MAX_EL][BLOCK];                /* incidence offsets [rad] */
    REAL nz[BLOCK], stall[BLOCK], airspeed[BLOCK]; /* out: body-z load factor, stall (0/1), |v - wind| */
} MCB;

/* Unpack the flat parameter vector (layout: jf_ref.c) and bake in the controls. */
static void PREPARE(const double *p, const double *controls, PREP *m)
{
    int n_all = (int)p[0], kmax = (int)p[1];
    double thr = controls[0] < 0 ? 0 : controls[0] > 1 ? 1 : controls[0];
    double surf[4];
    for (int j = 0; j < 4; j++) {
        double u = controls[1 + j];
        surf[j] = u < -1 ? -1 : u > 1 ? 1 : u;
    }
    m->mass = (REAL)p[2];
    m->thrust = (REAL)(thr * p[3]);
    m->thrust_lapse = (REAL)p[4];
    m->gravity = (REAL)p[5];
    for (int i = 0; i < 9; i++) {
        m->inertia[i] = (REAL)p[6 + i];
        m->inertia_inv[i] = (REAL)p[15 + i];
    }
    for (int k = 0; k < JF_ISA_LAYERS; k++) {
        m->isa_base[k] = (REAL)p[24 + k];
        m->isa_t[k] = (REAL)p[24 + JF_ISA_LAYERS + k];
        m->isa_p[k] = (REAL)p[24 + 2 * JF_ISA_LAYERS + k];
        m->isa_lapse[k] = (REAL)p[24 + 3 * JF_ISA_LAYERS + k];
    }
    const double *h = p + 24 + 4 * JF_ISA_LAYERS;
    m->isa_gas = (REAL)h[0];
    m->isa_g_over_r = (REAL)h[1];
    for (int k = 0; k < JF_ISA_LAYERS; k++) {
        double lapse = p[24 + 3 * JF_ISA_LAYERS + k];
        m->isa_iso[k] = lapse == 0.0 ? 1 : 0;
        m->isa_g_inv_lapse[k] = lapse == 0.0 ? 0 : (REAL)(-h[1] / lapse);
    }
    m->earth_radius = (REAL)h[2];
    m->rho_sl = (REAL)h[3];
    /* engine and angle-of-attack options: power, eta, T_s, gamma, n, seed_angle */
    double power = h[4], eta = h[5], t_static = h[6], gamma = h[7], n_exp = h[8];
    int propeller = power > 0.0 && t_static > 0.0 && eta > 0.0;
    m->prop_thrust = propeller && thr > 0.0 ? (REAL)(pow(thr, gamma) * t_static) : 0;
    m->prop_inv_v0 = propeller ? (REAL)(t_static / (eta * power)) : 0;
    m->prop_n = (REAL)n_exp;
    m->seed_angle = h[9] > 0.5;
    const double *el = h + 10;
    int stride = JF_EL_HEADER + 7 * kmax;
    int e = 0;
    for (int a = 0; a < n_all; a++, el += stride) {
        double area = el[5];
        if (area == 0.0) continue; /* no aerodynamic force (the seed's fuselage) */
        double inc = el[3], dih = el[4], defl = 0.0;
        for (int j = 0; j < 4; j++) {
            defl += el[6 + j] * surf[j];
            inc += el[10 + j] * surf[j];
        }
        defl = defl < -1 ? -1 : defl > 1 ? 1 : defl;
        double si = sin(inc), ci = cos(inc), sd = sin(dih), cdh = cos(dih);
        for (int i = 0; i < 3; i++) m->r[e][i] = (REAL)el[i];
        m->n[e][0] = (REAL)si; m->n[e][1] = (REAL)(ci * sd); m->n[e][2] = (REAL)(ci * cdh);
        m->c[e][0] = (REAL)ci; m->c[e][1] = (REAL)(-si * sd); m->c[e][2] = (REAL)(-si * cdh);
        m->area[e] = (REAL)area;
        m->symmetric[e] = el[14] > 0.5;
        m->seed_cliff[e] = el[15] > 0.5;
        m->cd90[e] = (REAL)el[16];
        m->cd0p[e] = (REAL)el[17];
        m->inv_blend[e] = (REAL)(1.0 / el[18]);
        int nk = (int)el[19];
        m->nk[e] = nk;
        const double *kn = el + JF_EL_HEADER, *cl = kn + kmax, *cd = cl + 3 * kmax;
        double up = defl < 0 ? -defl : 0.0, down = defl > 0 ? defl : 0.0;
        double vl[JF_MAX_K], vd[JF_MAX_K];
        for (int k = 0; k < nk; k++) {
            vl[k] = cl[k] + down * (cl[kmax + k] - cl[k]) + up * (cl[2 * kmax + k] - cl[k]);
            vd[k] = cd[k] + down * (cd[kmax + k] - cd[k]) + up * (cd[2 * kmax + k] - cd[k]);
            m->knot[e][k] = (REAL)kn[k];
        }
        m->lo[e] = (REAL)kn[0];
        m->hi[e] = (REAL)kn[nk - 1];
        m->cl0[e] = (REAL)vl[0];
        m->cd0[e] = (REAL)vd[0];
        /* lifting line (jaxflight.core.tables.lifting_line): a0 = the neutral table's slope on the
         * segment starting at or before the zero-lift angle x_ref; alpha0 = x_ref - C_L(x_ref) / a0
         * of the blended table (0 for symmetric tables). */
        double aspect = el[21], eff = el[22], x_ref = el[23];
        m->omk[e] = 0;
        m->alpha0[e] = 0;
        m->induced[e] = 0;
        if (aspect > 0.0) {
            int seg = 0;
            for (int k = 0; k < nk - 1; k++)
                if (x_ref >= kn[k]) seg = k;
            double a0 = (cl[seg + 1] - cl[seg]) / (kn[seg + 1] - kn[seg]);
            a0 = a0 > 0 ? a0 : 0;
            double induced = 1.0 / (3.14159265358979323846 * eff * aspect);
            double k_ll = 1.0 / (1.0 + a0 * 57.29577951308232 * induced);
            double cl_ref = vl[0];
            for (int k = 0; k < nk - 1; k++)
                if (x_ref >= kn[k] && x_ref <= kn[k + 1])
                    cl_ref = vl[k] + (vl[k + 1] - vl[k]) * (x_ref - kn[k]) / (kn[k + 1] - kn[k]);
            double a0ff = a0 > 0 ? x_ref - cl_ref / a0 : x_ref;
            m->omk[e] = (REAL)(1.0 - k_ll);
            m->alpha0[e] = (REAL)(m->symmetric[e] ? 0.0 : a0ff);
            m->induced[e] = (REAL)induced;
        }
        double sl_prev = 0.0, sd_prev = 0.0;
        for (int k = 0; k < nk - 1; k++) {
            double w = kn[k + 1] - kn[k];
            double sl = (vl[k + 1] - vl[k]) / w, sdd = (vd[k + 1] - vd[k]) / w;
            m->dcl[e][k] = (REAL)(sl - sl_prev);
            m->dcd[e][k] = (REAL)(sdd - sd_prev);
            sl_prev = sl;
            sd_prev = sdd;
        }
        e++;
    }
    m->n_el = e;
}

/* The tables' value at x_ref as PREPARE reads it (the last segment holding it; else the first knot's). */
static double CAT(value_at, SFX)(const double *kn, const double *row, int nk, double x_ref)
{
    double out = row[0];
    for (int k = 0; k < nk - 1; k++)
        if (x_ref >= kn[k] && x_ref <= kn[k + 1])
            out = row[k] + (row[k + 1] - row[k]) * (x_ref - kn[k]) / (kn[k + 1] - kn[k]);
    return out;
}

/* PREPARE for per-lane controls: the neutral controls' axes, tables and lifting line, plus each
 * element's control mixes and the down / up table rows as differences from the neutral one (the
 * tables are linear in the rows, so a lane's blend is neutral + max(d, 0) down + max(-d, 0) up). */
static void PREPARE_LANES(const double *p, PREP *m)
{
    const double zero[5] = {0, 0, 0, 0, 0};
    PREPARE(p, zero, m);
    int n_all = (int)p[0], kmax = (int)p[1];
    m->max_thrust = (REAL)p[3];
    const double *h = p + 24 + 4 * JF_ISA_LAYERS;
    double power = h[4], eta = h[5], t_static = h[6];
    m->static_thrust = power > 0.0 && t_static > 0.0 && eta > 0.0 ? (REAL)t_static : 0;
    m->throttle_exponent = (REAL)h[7];
    const double *el = h + 10;
    int stride = JF_EL_HEADER + 7 * kmax;
    int e = 0;
    for (int a = 0; a < n_all; a++, el += stride) {
        if (el[5] == 0.0) continue;
        int nk = (int)el[19], any_d = 0, any_i = 0;
        for (int j = 0; j < 4; j++) {
            m->dmix[e][j] = (REAL)el[6 + j];
            m->imix[e][j] = (REAL)el[10 + j];
            any_d |= el[6 + j] != 0.0;
            any_i |= el[10 + j] != 0.0;
        }
        m->blends[e] = any_d;
        m->turns[e] = any_i;
        const double *kn = el + JF_EL_HEADER, *cl = kn + kmax, *cd = cl + 3 * kmax;
        double aspect = el[21], x_ref = el[23];
        double a0 = 0.0;
        if (aspect > 0.0) {
            int seg = 0;
            for (int k = 0; k < nk - 1; k++)
                if (x_ref >= kn[k]) seg = k;
            a0 = (cl[seg + 1] - cl[seg]) / (kn[seg + 1] - kn[seg]);
        }
        for (int r = 0; r < 2; r++) { /* r = 0: down row, 1: up row, as differences from the neutral row */
            double vl[JF_MAX_K], vd[JF_MAX_K];
            for (int k = 0; k < nk; k++) {
                vl[k] = cl[(1 + r) * kmax + k] - cl[k];
                vd[k] = cd[(1 + r) * kmax + k] - cd[k];
            }
            m->cl0_d[e][r] = (REAL)vl[0];
            m->cd0_d[e][r] = (REAL)vd[0];
            m->alpha0_d[e][r] = aspect > 0.0 && a0 > 0.0 && !m->symmetric[e] ?
                (REAL)(-CAT(value_at, SFX)(kn, vl, nk, x_ref) / a0) : 0;
            double sl_prev = 0.0, sd_prev = 0.0;
            for (int k = 0; k < nk - 1; k++) {
                double w = kn[k + 1] - kn[k];
                double sl = (vl[k + 1] - vl[k]) / w, sdd = (vd[k + 1] - vd[k]) / w;
                m->dcl_d[e][r][k] = (REAL)(sl - sl_prev);
                m->dcd_d[e][r][k] = (REAL)(sdd - sd_prev);
                sl_prev = sl;
                sd_prev = sdd;
            }
        }
        e++;
    }
}

#define FOR_LANES _Pragma("omp simd") for (int i = 0; i < nb; i++)

/* y, dy: 13 rows of BLOCK lanes (position, velocity world; quaternion; omega body).
 * lanes = 0: the controls baked into *m by PREPARE. lanes = 1: u holds each lane's controls
 * (throttle, aileron, elevator, rudder, flap; clipped here) and the flap-table blend, the element
 * axes' rotation by the incidence controls and the thrust are computed per lane (PREPARE_LANES).
 * Always inlined into the two wrappers below, where `lanes` is a constant. */
static inline __attribute__((always_inline)) void DERIV_IMPL(const PREP *m, const REAL u[5][BLOCK], REAL y[13][BLOCK],
                                                             REAL dy[13][BLOCK], int nb, const int lanes, MCB *L,
                                                             const int mc)
{
    REAL R[9][BLOCK], vb[3][BLOCK], F[3][BLOCK], M[3][BLOCK], rho[BLOCK], expo[BLOCK], p0[BLOCK];
    REAL v[3][BLOCK], vn[BLOCK], vc[BLOCK], alpha[BLOCK], xc[BLOCK], xe[BLOCK], cl[BLOCK], cd[BLOCK];
    REAL thr[BLOCK], sf[4][BLOCK], nrm[3][BLOCK], down[BLOCK], up[BLOCK];
    const REAL deg = (REAL)57.29577951308232, tiny = (REAL)1e-12;

    FOR_LANES {
        REAL qw = y[6][i], qx = y[7][i], qy = y[8][i], qz = y[9][i];
        R[0][i] = 1 - 2 * (qy * qy + qz * qz); R[1][i] = 2 * (qx * qy - qw * qz); R[2][i] = 2 * (qx * qz + qw * qy);
        R[3][i] = 2 * (qx * qy + qw * qz); R[4][i] = 1 - 2 * (qx * qx + qz * qz); R[5][i] = 2 * (qy * qz - qw * qx);
        R[6][i] = 2 * (qx * qz - qw * qy); R[7][i] = 2 * (qy * qz + qw * qx); R[8][i] = 1 - 2 * (qx * qx + qy * qy);
        REAL wx = y[3][i], wy = y[4][i], wz = y[5][i]; /* calm air: v_air = v */
        if (mc) {
            wx -= L->wind[0][i]; wy -= L->wind[1][i]; wz -= L->wind[2][i];
            L->airspeed[i] = SQRT(wx * wx + wy * wy + wz * wz);
            L->stall[i] = 0;
        }
        vb[0][i] = R[0][i] * wx + R[3][i] * wy + R[6][i] * wz;
        vb[1][i] = R[1][i] * wx + R[4][i] * wy + R[7][i] * wz;
        vb[2][i] = R[2][i] * wx + R[5][i] * wy + R[8][i] * wz;
    }
    if (lanes) {
        FOR_LANES { /* clip the controls: throttle to [0, 1], surfaces to [-1, 1] */
            REAL t = u[0][i];
            thr[i] = t < 0 ? 0 : t > 1 ? 1 : t;
            for (int j = 0; j < 4; j++) {
                REAL s = u[1 + j][i];
                sf[j][i] = s < -1 ? -1 : s > 1 ? 1 : s;
            }
        }
    }
    /* Constants in locals: gcc does not if-convert several selects loading from *m (then the loop stays scalar). */
    REAL ib[JF_ISA_LAYERS], it[JF_ISA_LAYERS], ip[JF_ISA_LAYERS], il[JF_ISA_LAYERS], ig[JF_ISA_LAYERS], ii[JF_ISA_LAYERS];
    for (int k = 0; k < JF_ISA_LAYERS; k++) {
        ib[k] = m->isa_base[k]; it[k] = m->isa_t[k]; ip[k] = m->isa_p[k];
        il[k] = m->isa_lapse[k]; ig[k] = m->isa_g_inv_lapse[k]; ii[k] = m->isa_iso[k];
    }
    const REAL earth = m->earth_radius, g_over_r = m->isa_g_over_r, gas = m->isa_gas;
    const REAL inv_rho_sl = 1 / m->rho_sl, thrust = m->thrust, thrust_lapse = m->thrust_lapse;
    const REAL prop_thrust = m->prop_thrust, prop_inv_v0 = m->prop_inv_v0, prop_n = m->prop_n;
    const REAL t_max = m->max_thrust, t_static = m->static_thrust, gamma = m->throttle_exponent;
    FOR_LANES {
        /* ISA: geopotential altitude, layer by comparisons, pressure exponent. */
        REAL hgt = y[2][i];
        hgt = hgt < (REAL)-5000 ? (REAL)-5000 : hgt > (REAL)80000 ? (REAL)80000 : hgt;
        REAL hg = earth * hgt / (earth + hgt);
        REAL base = ib[0], t0 = it[0], pb = ip[0], lapse = il[0], ginv = ig[0], gm = ii[0];
#define JF_ISA_LAYER(k)                                    \
        {                                                  \
            const int up = hg >= ib[k];                    \
            base = up ? ib[k] : base;                      \
            t0 = up ? it[k] : t0;                          \
            pb = up ? ip[k] : pb;                          \
            lapse = up ? il[k] : lapse;                    \
            ginv = up ? ig[k] : ginv;                      \
            gm = up ? ii[k] : gm;                          \
        }
        JF_ISA_LAYER(1) JF_ISA_LAYER(2) JF_ISA_LAYER(3) JF_ISA_LAYER(4) /* JF_ISA_LAYERS = 5 */
#undef JF_ISA_LAYER
        REAL dh = hg - base;
        REAL ratio = 1 + lapse * dh / t0;
        alpha[i] = ratio > (REAL)1e-6 ? ratio : (REAL)1e-6; /* the log's argument (1 when isothermal) */
        /* p = p_b exp(a + b log ratio): isothermal a = -g/(R L) dh, b = 0; else a = 0, b = -g/(R L). */
        expo[i] = -g_over_r * gm * dh / t0;
        xc[i] = ginv;
        p0[i] = pb;
        rho[i] = gas * (t0 + lapse * dh + (mc ? L->dtemp[i] : 0)); /* R T, for the division below */
    }
    FOR_LANES { /* libm (libmvec): pressure, density, thrust lapse */
        REAL pr = p0[i] * EXP(expo[i] + xc[i] * LOG(alpha[i]));
        REAL rh = pr / rho[i];
        rho[i] = rh;
        REAL sigma = rh * inv_rho_sl;
        REAL lapse = EXP(thrust_lapse * LOG(sigma > 0 ? sigma : 1));
        lapse = sigma > 0 ? lapse : 0;
        p0[i] = lapse;
        F[0][i] = (lanes ? thr[i] * t_max : thrust) * lapse;
        F[1][i] = 0; F[2][i] = 0; M[0][i] = 0; M[1][i] = 0; M[2][i] = 0;
    }
    if (lanes ? t_static > 0 : prop_thrust > 0) {
        FOR_LANES { /* propeller: soft minimum of the static thrust and eta P / u; throttle^gamma T_s */
            REAL ratio = (vb[0][i] > 0 ? vb[0][i] : 0) * prop_inv_v0;
            REAL rn = EXP(prop_n * LOG(ratio > 0 ? ratio : 1));
            rn = ratio > 0 ? rn : 0;
            REAL shape = EXP(-LOG(1 + rn) / prop_n);
            REAL tp = prop_thrust;
            if (lanes) {
                REAL t = thr[i];
                tp = EXP(gamma * LOG(t > 0 ? t : 1)) * t_static;
                tp = t > 0 ? tp : 0;
            }
            F[0][i] += tp * shape * p0[i];
        }
    }

    if (mc) FOR_LANES { F[0][i] *= L->thrust_s[i]; }

    for (int e = 0; e < m->n_el; e++) {
        const REAL rx = m->r[e][0], ry = m->r[e][1], rz = m->r[e][2];
        const REAL nx = m->n[e][0], ny = m->n[e][1], nz = m->n[e][2];
        const REAL cx = m->c[e][0], cy = m->c[e][1], cz = m->c[e][2];
        const int turns = lanes && (m->turns[e] || (mc && m->inc_mask[e])), blends = lanes && m->blends[e];
        const int offset = mc && m->inc_mask[e], coef = mc && m->coef_mask[e];
        const REAL *restrict cls = mc ? L->cl_s[e] : 0, *restrict clo = mc ? L->cl_o[e] : 0;
        const REAL *restrict cds = mc ? L->cd_s[e] : 0, *restrict cdo = mc ? L->cd_o[e] : 0;
        const REAL *restrict ioff = mc ? L->inc[e] : 0;
        if (turns) {
            const REAL m0 = m->imix[e][0], m1 = m->imix[e][1], m2 = m->imix[e][2], m3 = m->imix[e][3];
            /* libm: the normal and chord turned by the incidence controls, n0 cos t + c0 sin t. sin and cos
             * in two loops: in one, gcc fuses them into a sincos that has no vector variant. */
            FOR_LANES {
                REAL t = m0 * sf[0][i] + m1 * sf[1][i] + m2 * sf[2][i] + m3 * sf[3][i];
                t += offset ? ioff[i] : 0;
                xc[i] = t;
                xe[i] = SIN(t);
            }
            FOR_LANES {
                REAL st = xe[i], ct = COS(xc[i]);
                REAL p = y[10][i], q = y[11][i], r = y[12][i];
                REAL ax = mc ? rx - L->cg[0][i] : rx, ay = mc ? ry - L->cg[1][i] : ry, az = mc ? rz - L->cg[2][i] : rz;
                REAL a = vb[0][i] + (q * az - r * ay), b = vb[1][i] + (r * ax - p * az), c = vb[2][i] + (p * ay - q * ax);
                v[0][i] = a; v[1][i] = b; v[2][i] = c;
                REAL ex = nx * ct + cx * st, ey = ny * ct + cy * st, ez = nz * ct + cz * st;
                REAL fx = cx * ct - nx * st, fy = cy * ct - ny * st, fz = cz * ct - nz * st;
                nrm[0][i] = ex; nrm[1][i] = ey; nrm[2][i] = ez;
                vn[i] = a * ex + b * ey + c * ez;
                vc[i] = a * fx + b * fy + c * fz;
            }
        } else {
            FOR_LANES {
                REAL p = y[10][i], q = y[11][i], r = y[12][i];
                REAL ax = mc ? rx - L->cg[0][i] : rx, ay = mc ? ry - L->cg[1][i] : ry, az = mc ? rz - L->cg[2][i] : rz;
                REAL a = vb[0][i] + (q * az - r * ay), b = vb[1][i] + (r * ax - p * az), c = vb[2][i] + (p * ay - q * ax);
                v[0][i] = a; v[1][i] = b; v[2][i] = c;
                vn[i] = a * nx + b * ny + c * nz;
                vc[i] = a * cx + b * cy + c * cz;
            }
        }
        if (m->seed_angle) {
            FOR_LANES { /* the seed's asin(d . n): the flow angle against its component normal to n */
                REAL a = v[0][i], b = v[1][i], c = v[2][i];
                REAL w2 = a * a + b * b + c * c - vn[i] * vn[i];
                vc[i] = SQRT(w2 > 0 ? w2 : 0);
            }
        }
        FOR_LANES { /* libm */
            REAL at = ATAN2(-vn[i], vc[i]) * deg;
            alpha[i] = ((vn[i] == 0) & (vc[i] == 0)) ? 0 : at;
        }
        if (mc && m->stall_check[e]) {
            const REAL slo = m->stall_lo[e], shi = m->stall_hi[e];
            FOR_LANES {
                REAL a = v[0][i], b = v[1][i], c = v[2][i];
                int beyond = (alpha[i] > shi) | (alpha[i] < slo);
                L->stall[i] = (beyond & (a * a + b * b + c * c > 0)) ? 1 : L->stall[i];
            }
        }
        const int sym = m->symmetric[e], nk = m->nk[e];
        const REAL lo = m->lo[e], hi = m->hi[e], omk = m->omk[e], al0 = m->alpha0[e], induced = m->induced[e];
        const REAL a0raw = m->a0raw[e], xref = m->xref[e], cr0 = m->clref[e][0], cr1 = m->clref[e][1], cr2 = m->clref[e][2];
        const REAL cl0 = m->cl0[e], cd0 = m->cd0[e];
        if (blends) { /* per-lane deflection: blend the down / up rows' ramp sums in by max(+-d, 0) */
            const REAL d0 = m->dmix[e][0], d1 = m->dmix[e][1], d2 = m->dmix[e][2], d3 = m->dmix[e][3];
            const REAL a0d = m->alpha0_d[e][0], a0u = m->alpha0_d[e][1];
            const REAL cl0d = m->cl0_d[e][0], cl0u = m->cl0_d[e][1], cd0d = m->cd0_d[e][0], cd0u = m->cd0_d[e][1];
            FOR_LANES {
                REAL d = d0 * sf[0][i] + d1 * sf[1][i] + d2 * sf[2][i] + d3 * sf[3][i];
                d = d < -1 ? -1 : d > 1 ? 1 : d;
                REAL dn = d > 0 ? d : 0, dp = d < 0 ? -d : 0;
                down[i] = dn; up[i] = dp;
                REAL a0l = al0 + dn * a0d + dp * a0u, omkl = omk;
                if (coef) { /* the lane's C_L scale and offset move the lifting line's slope and zero-lift angle */
                    REAL s = cls[i], a0 = s * a0raw;
                    a0 = a0 > 0 ? a0 : 0;
                    omkl = 1 - 1 / (1 + a0 * deg * induced);
                    REAL clr = s * (cr0 + dn * cr1 + dp * cr2) + clo[i];
                    a0l = sym ? 0 : xref - (a0 > 0 ? clr / (a0 > 0 ? a0 : 1) : 0);
                }
                REAL x = sym ? FABS(alpha[i]) : alpha[i];
                x = x - omkl * (x - a0l);
                xe[i] = x;
                x = x < lo ? lo : x > hi ? hi : x;
                xc[i] = x;
                cl[i] = cl0 + dn * cl0d + dp * cl0u;
                cd[i] = cd0 + dn * cd0d + dp * cd0u;
            }
            for (int k = 0; k < nk - 1; k++) {
                const REAL xk = m->knot[e][k], sl = m->dcl[e][k], sd = m->dcd[e][k];
                const REAL sld = m->dcl_d[e][0][k], slu = m->dcl_d[e][1][k], sdd = m->dcd_d[e][0][k], sdu = m->dcd_d[e][1][k];
                FOR_LANES {
                    REAL t = xc[i] - xk;
                    t = t > 0 ? t : 0;
                    cl[i] += (sl + down[i] * sld + up[i] * slu) * t;
                    cd[i] += (sd + down[i] * sdd + up[i] * sdu) * t;
                }
            }
        } else {
            FOR_LANES {
                REAL a0l = al0, omkl = omk;
                if (coef) {
                    REAL s = cls[i], a0 = s * a0raw;
                    a0 = a0 > 0 ? a0 : 0;
                    omkl = 1 - 1 / (1 + a0 * deg * induced);
                    REAL clr = s * cr0 + clo[i];
                    a0l = sym ? 0 : xref - (a0 > 0 ? clr / (a0 > 0 ? a0 : 1) : 0);
                }
                REAL x = sym ? FABS(alpha[i]) : alpha[i];
                x = x - omkl * (x - a0l);
                xe[i] = x;
                x = x < lo ? lo : x > hi ? hi : x;
                xc[i] = x;
                cl[i] = cl0;
                cd[i] = cd0;
            }
            for (int k = 0; k < nk - 1; k++) {
                const REAL xk = m->knot[e][k], sl = m->dcl[e][k], sd = m->dcd[e][k];
                FOR_LANES {
                    REAL t = xc[i] - xk;
                    t = t > 0 ? t : 0;
                    cl[i] += sl * t;
                    cd[i] += sd * t;
                }
            }
        }
        const REAL cd90 = m->cd90[e], cd0p = m->cd0p[e], inv_blend = m->inv_blend[e], qsa = (REAL)0.5 * m->area[e];
        const int cliff = m->seed_cliff[e];
        FOR_LANES {
            REAL al = alpha[i], x = xe[i];
            REAL clt = coef ? cls[i] * cl[i] + clo[i] : cl[i];
            REAL cdt = coef ? cds[i] * cd[i] + cdo[i] : cd[i];
            REAL lift_c = (sym && al < 0) ? -clt : clt, drag_c = cdt + induced * clt * clt;
            REAL un = vn[i], uc = vc[i];
            REAL hyp2 = un * un + uc * uc;
            REAL ih = 1 / SQRT(hyp2 > 0 ? hyp2 : 1);
            ih = hyp2 > 0 ? ih : 0;
            REAL sa = -un * ih, ca = hyp2 > 0 ? uc * ih : 1;
            REAL beyond = x - hi > lo - x ? x - hi : lo - x;
            REAL w = beyond * inv_blend;
            w = w < 0 ? 0 : w > 1 ? 1 : w;
            w = w * w * (3 - 2 * w);
            lift_c = (1 - w) * lift_c + w * (cd90 * sa * ca);
            drag_c = (1 - w) * drag_c + w * (cd0p + cd90 * sa * sa);
            const int cut = cliff & (beyond > 0);
            lift_c = cut ? 0 : lift_c;
            drag_c = cut ? (REAL)0.5 : drag_c;
            REAL ex = turns ? nrm[0][i] : nx, ey = turns ? nrm[1][i] : ny, ez = turns ? nrm[2][i] : nz;
            REAL a = v[0][i], b = v[1][i], c = v[2][i];
            REAL v2 = a * a + b * b + c * c;
            int felt = v2 > tiny;
            REAL inv_speed = 1 / SQRT(felt ? v2 : 1);
            REAL dx = -a * inv_speed, dy_ = -b * inv_speed, dz = -c * inv_speed;
            REAL nd = ex * dx + ey * dy_ + ez * dz;
            REAL lx = ex - nd * dx, ly = ey - nd * dy_, lz = ez - nd * dz;
            int has_lift = v2 - un * un > tiny;
            REAL len2 = lx * lx + ly * ly + lz * lz;
            REAL il = 1 / SQRT(has_lift ? len2 : 1);
            il = has_lift ? il : 0;
            REAL qs = felt ? qsa * rho[i] * v2 : 0;
            REAL fl = qs * lift_c * il, fd = qs * drag_c;
            REAL fx = fl * lx + fd * dx, fy = fl * ly + fd * dy_, fz = fl * lz + fd * dz;
            F[0][i] += fx; F[1][i] += fy; F[2][i] += fz;
            REAL ax = mc ? rx - L->cg[0][i] : rx, ay = mc ? ry - L->cg[1][i] : ry, az = mc ? rz - L->cg[2][i] : rz;
            M[0][i] += ay * fz - az * fy;
            M[1][i] += az * fx - ax * fz;
            M[2][i] += ax * fy - ay * fx;
        }
    }

    const REAL *I = m->inertia, *J = m->inertia_inv;
    const REAL inv_mass = 1 / m->mass, g = m->gravity, g0 = (REAL)9.80665;
    FOR_LANES {
        REAL fx = F[0][i], fy = F[1][i], fz = F[2][i];
        REAL ims = mc ? inv_mass / L->mass_s[i] : inv_mass, isc = mc ? L->inertia_s[i] : 1;
        if (mc) L->nz[i] = fz * ims / g0;
        dy[0][i] = y[3][i]; dy[1][i] = y[4][i]; dy[2][i] = y[5][i];
        dy[3][i] = (R[0][i] * fx + R[1][i] * fy + R[2][i] * fz) * ims;
        dy[4][i] = (R[3][i] * fx + R[4][i] * fy + R[5][i] * fz) * ims;
        dy[5][i] = (R[6][i] * fx + R[7][i] * fy + R[8][i] * fz) * ims - g;
        REAL qw = y[6][i], qx = y[7][i], qy = y[8][i], qz = y[9][i];
        REAL p = y[10][i], q = y[11][i], r = y[12][i];
        dy[6][i] = (REAL)0.5 * (-qx * p - qy * q - qz * r);
        dy[7][i] = (REAL)0.5 * (qw * p + qy * r - qz * q);
        dy[8][i] = (REAL)0.5 * (qw * q + qz * p - qx * r);
        dy[9][i] = (REAL)0.5 * (qw * r + qx * q - qy * p);
        REAL hx = I[0] * p + I[1] * q + I[2] * r, hy = I[3] * p + I[4] * q + I[5] * r, hz = I[6] * p + I[7] * q + I[8] * r;
        hx *= isc; hy *= isc; hz *= isc; /* the lane's inertia: the tensor times mass_scale * inertia_scale */
        REAL mx = M[0][i] - (q * hz - r * hy), my = M[1][i] - (r * hx - p * hz), mz = M[2][i] - (p * hy - q * hx);
        REAL iinv = mc ? 1 / isc : 1;
        dy[10][i] = (J[0] * mx + J[1] * my + J[2] * mz) * iinv;
        dy[11][i] = (J[3] * mx + J[4] * my + J[5] * mz) * iinv;
        dy[12][i] = (J[6] * mx + J[7] * my + J[8] * mz) * iinv;
    }
}

static void DERIV(const PREP *m, REAL y[13][BLOCK], REAL dy[13][BLOCK], int nb)
{
    DERIV_IMPL(m, 0, y, dy, nb, 0, 0, 0);
}

static void DERIV_LANES(const PREP *m, const REAL u[5][BLOCK], REAL y[13][BLOCK], REAL dy[13][BLOCK], int nb)
{
    DERIV_IMPL(m, u, y, dy, nb, 1, 0, 0);
}

/* A Monte Carlo lane's derivative: per-lane controls, wind, dispersion, temperature; diagnostics into *L. */
static void DERIV_MC(const PREP *m, const REAL u[5][BLOCK], REAL y[13][BLOCK], REAL dy[13][BLOCK], int nb, MCB *L)
{
    DERIV_IMPL(m, u, y, dy, nb, 1, L, 1);
}

/* One state derivative: shared controls (u == 0) or per-lane ones. */
static inline void DERIV_ANY(const PREP *m, const REAL u[5][BLOCK], REAL y[13][BLOCK], REAL dy[13][BLOCK], int nb)
{
    if (u) DERIV_LANES(m, u, y, dy, nb);
    else DERIV(m, y, dy, nb);
}

/* One Euler or RK4 step of a block, the quaternion renormalised; u: per-lane controls or 0 (shared). */
static void STEP_BLOCK(const PREP *m, const REAL u[5][BLOCK], REAL y[13][BLOCK], int nb, REAL dt, int rk4)
{
    REAL k[13][BLOCK];
    if (!rk4) {
        DERIV_ANY(m, u, y, k, nb);
        for (int j = 0; j < 13; j++) FOR_LANES { y[j][i] += dt * k[j][i]; }
    } else {
        REAL t[13][BLOCK], acc[13][BLOCK];
        const REAL h = dt / 2;
        DERIV_ANY(m, u, y, k, nb);
        for (int j = 0; j < 13; j++) FOR_LANES { acc[j][i] = k[j][i]; t[j][i] = y[j][i] + h * k[j][i]; }
        DERIV_ANY(m, u, t, k, nb);
        for (int j = 0; j < 13; j++) FOR_LANES { acc[j][i] += 2 * k[j][i]; t[j][i] = y[j][i] + h * k[j][i]; }
        DERIV_ANY(m, u, t, k, nb);
        for (int j = 0; j < 13; j++) FOR_LANES { acc[j][i] += 2 * k[j][i]; t[j][i] = y[j][i] + dt * k[j][i]; }
        DERIV_ANY(m, u, t, k, nb);
        const REAL s = dt / 6;
        for (int j = 0; j < 13; j++) FOR_LANES { y[j][i] += s * (acc[j][i] + k[j][i]); }
    }
    FOR_LANES {
        REAL qw = y[6][i], qx = y[7][i], qy = y[8][i], qz = y[9][i];
        REAL inv = 1 / SQRT(qw * qw + qx * qx + qy * qy + qz * qz);
        y[6][i] = qw * inv; y[7][i] = qx * inv; y[8][i] = qy * inv; y[9][i] = qz * inv;
    }
}

/* Advance n lanes (state: 13 rows of n, row-major) by `steps` steps; OpenMP over blocks of lanes. */
void ROLLOUT(const double *params, const double *controls, REAL *state, long n, long steps, double dt, int rk4)
{
    PREP m;
    PREPARE(params, controls, &m);
    long nblocks = (n + BLOCK - 1) / BLOCK;
    /* No more threads than blocks: an idle OpenMP thread spin-waits at the barrier, and on a
     * machine whose cores are hyperthread siblings that made one-block runs 20x slower. Dynamic
     * schedule: on a shared machine a descheduled thread's blocks go to the other threads. */
    int threads = omp_get_max_threads();
    threads = nblocks < threads ? (int)nblocks : threads;
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads)
    for (long b = 0; b < nblocks; b++) {
        REAL y[13][BLOCK];
        long i0 = b * BLOCK;
        int nb = (int)(n - i0 < BLOCK ? n - i0 : BLOCK);
        for (int j = 0; j < 13; j++)
            for (int i = 0; i < nb; i++) y[j][i] = state[j * n + i0 + i];
        for (long s = 0; s < steps; s++) STEP_BLOCK(&m, 0, y, nb, (REAL)dt, rk4);
        for (int j = 0; j < 13; j++)
            for (int i = 0; i < nb; i++) state[j * n + i0 + i] = y[j][i];
    }
}

/* Advance n lanes, each with its own controls (5 rows of n: throttle, aileron, elevator, rudder,
 * flap; held over the call's steps, clipped, blended and turned every step like jaxflight's step). */
void ROLLOUT_LANES(const double *params, const REAL *controls, REAL *state, long n, long steps, double dt, int rk4)
{
    PREP m;
    PREPARE_LANES(params, &m);
    long nblocks = (n + BLOCK - 1) / BLOCK;
    int threads = omp_get_max_threads();
    threads = nblocks < threads ? (int)nblocks : threads;
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads)
    for (long b = 0; b < nblocks; b++) {
        REAL y[13][BLOCK], u[5][BLOCK];
        long i0 = b * BLOCK;
        int nb = (int)(n - i0 < BLOCK ? n - i0 : BLOCK);
        for (int j = 0; j < 13; j++)
            for (int i = 0; i < nb; i++) y[j][i] = state[j * n + i0 + i];
        for (int j = 0; j < 5; j++)
            for (int i = 0; i < nb; i++) u[j][i] = controls[j * n + i0 + i];
        for (long s = 0; s < steps; s++) STEP_BLOCK(&m, (const REAL (*)[BLOCK])u, y, nb, (REAL)dt, rk4);
        for (int j = 0; j < 13; j++)
            for (int i = 0; i < nb; i++) state[j * n + i0 + i] = y[j][i];
    }
}

#undef DERIV
#undef DERIV_IMPL
#undef DERIV_LANES
#undef DERIV_ANY
#undef ROLLOUT_LANES
#undef ROLLOUT
