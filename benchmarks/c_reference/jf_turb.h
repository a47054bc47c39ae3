/* Dryden turbulence of jaxflight.environment.wind in plain C, per lane (structure of arrays).
 *
 * Included by jf_ref.c after jf_model.h, with the same REAL / SFX / libm macros. The same
 * discretisation and the same counter-hash noise as wind.py:
 *   - step_noise: _mix32 (Wellons' lowbias32) of the step index and the lane's two key words,
 *     three 32-bit words split into five 16-bit integers, uniform on (-sqrt 3, sqrt 3);
 *   - dryden_parameters: MIL-F-8785C, low-altitude formulas below 1000 ft, the exceedance chart
 *     (piecewise linear, clipped) above 2000 ft, linear in between; sigmas times the lane's scale;
 *   - dryden_step: the exact first-order step of the u filter and of the two-lag cascades of
 *     v and w (the lag-pair covariance by its Taylor series below h = 0.5, closed forms above).
 * No library calls other than exp / log / expm1 / sqrt (libmvec).
 */

#define TURB CAT(turb, SFX)
#define TURB_PREPARE CAT(turb_prepare, SFX)
#define TURB_NOISE CAT(turb_noise, SFX)
#define TURB_PARAMS CAT(turb_params, SFX)
#define TURB_STEP CAT(turb_step, SFX)
#define TURB_OUTPUT CAT(turb_output, SFX)
#define TURB_START CAT(turb_start, SFX)
#define JF_TURBULENCE CAT(jf_turbulence, SFX)
#define JF_POE 12

typedef struct {
    REAL w20, sigma2000;                       /* [m/s] */
    REAL poe_alt[JF_POE], poe_s0, poe_ds[JF_POE]; /* chart: knots [ft], value at the first, slope changes */
} TURB;

/* tp: [w20, POE altitudes (12) [ft], POE sigmas (12) [m/s]] */
static void TURB_PREPARE(const double *tp, TURB *t)
{
    const double *alt = tp + 1, *sig = tp + 1 + JF_POE;
    t->w20 = (REAL)tp[0];
    double prev = 0.0;
    for (int k = 0; k < JF_POE; k++) t->poe_alt[k] = (REAL)alt[k];
    t->poe_s0 = (REAL)sig[0];
    for (int k = 0; k < JF_POE - 1; k++) {
        double s = (sig[k + 1] - sig[k]) / (alt[k + 1] - alt[k]);
        t->poe_ds[k] = (REAL)(s - prev);
        prev = s;
    }
    t->sigma2000 = 0;
    for (int k = 0; k < JF_POE - 1; k++)
        if (2000.0 >= alt[k] && 2000.0 <= alt[k + 1])
            t->sigma2000 = (REAL)(sig[k] + (sig[k + 1] - sig[k]) * (2000.0 - alt[k]) / (alt[k + 1] - alt[k]));
}

static inline uint32_t CAT(mix32, SFX)(uint32_t x)
{
    x ^= x >> 16;
    x *= 0x7FEB352Du;
    x ^= x >> 15;
    x *= 0x846CA68Bu;
    return x ^ (x >> 16);
}

/* n: 5 rows of unit-variance noise of step k for the lanes' key words (w0, w1). */
static void TURB_NOISE(const uint32_t *w0, const uint32_t *w1, uint32_t k, REAL n[5][BLOCK], int nb)
{
    const uint32_t golden = 0x9E3779B9u;
    const float res = 1.0f / 65536.0f, width = (float)(2.0 * 1.7320508075688772);
    FOR_LANES {
        uint32_t base = CAT(mix32, SFX)(CAT(mix32, SFX)(k ^ w1[i]) ^ w0[i]);
        uint32_t b0 = CAT(mix32, SFX)(base + golden * 1u), b1 = CAT(mix32, SFX)(base + golden * 2u);
        uint32_t b2 = CAT(mix32, SFX)(base + golden * 3u);
        /* float32 as wind.py (whatever REAL is): the noise is a float32 quantity there */
        n[0][i] = (REAL)((((float)(b0 >> 16) + 0.5f) * res - 0.5f) * width);
        n[1][i] = (REAL)((((float)(b1 >> 16) + 0.5f) * res - 0.5f) * width);
        n[2][i] = (REAL)((((float)(b2 >> 16) + 0.5f) * res - 0.5f) * width);
        n[3][i] = (REAL)((((float)(b0 & 0xFFFFu) + 0.5f) * res - 0.5f) * width);
        n[4][i] = (REAL)((((float)(b1 & 0xFFFFu) + 0.5f) * res - 0.5f) * width);
    }
}

/* par: 4 rows (sigma_uv, sigma_w, L_uv, L_w) at heights above ground h [m], intensity scales sc. */
static void TURB_PARAMS(const TURB *t, const REAL *h, const REAL *sc, REAL par[4][BLOCK], int nb)
{
    const REAL ft = (REAL)0.3048, w20 = t->w20, s2000 = t->sigma2000, s0 = t->poe_s0;
    const REAL high_l = (REAL)(1750.0 * 0.3048), lo_alt = t->poe_alt[0], hi_alt = t->poe_alt[JF_POE - 1];
    REAL hf[BLOCK], sh[BLOCK];
    FOR_LANES {
        REAL x = h[i] > (REAL)(10.0 * 0.3048) ? h[i] : (REAL)(10.0 * 0.3048);
        x = x / ft;
        hf[i] = x;
        sh[i] = x < lo_alt ? lo_alt : x > hi_alt ? hi_alt : x;
        par[0][i] = s0;
    }
    for (int k = 0; k < JF_POE - 1; k++) {
        const REAL xk = t->poe_alt[k], ds = t->poe_ds[k];
        FOR_LANES {
            REAL d = sh[i] - xk;
            par[0][i] += ds * (d > 0 ? d : 0);
        }
    }
    FOR_LANES { /* libm */
        REAL x = hf[i];
        REAL hl = x < 1000 ? x : (REAL)1000;
        REAL lb = LOG((REAL)0.177 + (REAL)0.000823 * hl);
        REAL sw = (REAL)0.1 * w20;
        REAL suv = sw * EXP((REAL)-0.4 * lb);
        REAL luv = hl * EXP((REAL)-1.2 * lb) * ft;
        REAL lw = hl * ft;
        REAL wgt = (x - 1000) / 1000;
        wgt = wgt < 0 ? 0 : wgt > 1 ? 1 : wgt;
        REAL shi = x >= 2000 ? par[0][i] : s2000;
        par[0][i] = (suv + wgt * (shi - suv)) * sc[i];
        par[1][i] = (sw + wgt * (shi - sw)) * sc[i];
        par[2][i] = luv + wgt * (high_l - luv);
        par[3][i] = lw + wgt * (high_l - lw);
    }
}

/* The lag pair's exact step: x1' = e x1 + l11 n1, x2' = e (x2 + h x1) + l21 n1 + l22 n2 (wind.py). */
#define JF_LAG_PAIR(x1, x2, hh, n1, n2)                                                    \
    {                                                                                      \
        REAL hv = (hh);                                                                    \
        int small = hv < (REAL)0.5;                                                        \
        REAL hs = small ? hv : (REAL)0.5, term = hs, i0 = 0, i1 = 0, i2 = 0;               \
        for (int j = 0; j < 14; j++) {                                                     \
            i0 = i0 + term / (REAL)(j + 1);                                                \
            i1 = i1 + term * hs / (REAL)(j + 2);                                           \
            i2 = i2 + term * hs * hs / (REAL)(j + 3);                                      \
            term = term * ((REAL)-2 * hs) / (REAL)(j + 1);                                 \
        }                                                                                  \
        REAL hl = small ? (REAL)0.5 : hv;                                                  \
        REAL e2 = EXP((REAL)-2 * hl);                                                      \
        REAL c0 = (REAL)-0.5 * EXPM1((REAL)-2 * hl);                                       \
        REAL c1 = (REAL)0.25 * (1 - e2 * (1 + 2 * hl));                                    \
        REAL c2 = (REAL)0.25 * (1 - e2 * (1 + 2 * hl + 2 * hl * hl));                      \
        i0 = small ? i0 : c0; i1 = small ? i1 : c1; i2 = small ? i2 : c2;                  \
        REAL decay = EXP(-hv);                                                             \
        REAL l11 = SQRT(i0), l21 = i1 / l11, r22 = i2 - l21 * l21;                         \
        REAL l22 = SQRT(r22 > 0 ? r22 : 0);                                                \
        REAL a1 = decay * (x1) + l11 * (n1);                                               \
        (x2) = decay * ((x2) + hv * (x1)) + l21 * (n1) + l22 * (n2);                      \
        (x1) = a1;                                                                         \
    }

/* s: 5 rows of filter states (u, v1, v2, w1, w2), advanced in place by dt at airspeeds v. */
static void TURB_STEP(REAL s[5][BLOCK], const REAL n[5][BLOCK], const REAL *v, const REAL par[4][BLOCK], REAL dt,
                      int nb)
{
    FOR_LANES { /* libm */
        REAL sp = v[i] > 1 ? v[i] : (REAL)1; /* MIN_AIRSPEED */
        REAL hu = dt * sp / par[2][i];
        REAL au = EXP(-hu);
        s[0][i] = au * s[0][i] + SQRT(-EXPM1((REAL)-2 * hu)) * n[0][i];
    }
    FOR_LANES {
        REAL sp = v[i] > 1 ? v[i] : (REAL)1;
        REAL x1 = s[1][i], x2 = s[2][i];
        JF_LAG_PAIR(x1, x2, dt * sp / par[2][i], n[1][i], n[2][i])
        s[1][i] = x1; s[2][i] = x2;
    }
    FOR_LANES {
        REAL sp = v[i] > 1 ? v[i] : (REAL)1;
        REAL x1 = s[3][i], x2 = s[4][i];
        JF_LAG_PAIR(x1, x2, dt * sp / par[3][i], n[3][i], n[4][i])
        s[3][i] = x1; s[4][i] = x2;
    }
}

/* g: body-axes turbulence velocity (u_g, v_g, w_g) [m/s] of filter states s. */
static void TURB_OUTPUT(const REAL s[5][BLOCK], const REAL par[4][BLOCK], REAL g[3][BLOCK], int nb)
{
    const REAL r3 = (REAL)1.7320508075688772, one_r3 = (REAL)(1.0 - 1.7320508075688772);
    FOR_LANES {
        g[0][i] = par[0][i] * s[0][i];
        g[1][i] = par[0][i] * (r3 * s[1][i] + one_r3 * s[2][i]);
        g[2][i] = par[1][i] * (r3 * s[3][i] + one_r3 * s[4][i]);
    }
}

/* Test entry: `steps` turbulence steps from step k0 at constant heights h, airspeeds v and scales sc.
 * state: 5 rows of n (in place); out: 3 rows of n, the output after the last step. */
void JF_TURBULENCE(const double *tp, const uint32_t *words, REAL *state, const REAL *h, const REAL *v,
                   const REAL *sc, long n, long k0, long steps, double dt, REAL *out)
{
    TURB t;
    TURB_PREPARE(tp, &t);
    long nblocks = (n + BLOCK - 1) / BLOCK;
#pragma omp parallel for schedule(dynamic, 1)
    for (long b = 0; b < nblocks; b++) {
        REAL s[5][BLOCK], nz[5][BLOCK], par[4][BLOCK], g[3][BLOCK];
        long i0 = b * BLOCK;
        int nb = (int)(n - i0 < BLOCK ? n - i0 : BLOCK);
        for (int j = 0; j < 5; j++)
            for (int i = 0; i < nb; i++) s[j][i] = state[j * n + i0 + i];
        TURB_PARAMS(&t, h + i0, sc + i0, par, nb);
        for (long k = k0; k < k0 + steps; k++) {
            TURB_NOISE(words + i0, words + n + i0, (uint32_t)k, nz, nb);
            TURB_STEP(s, (const REAL (*)[BLOCK])nz, v + i0, (const REAL (*)[BLOCK])par, (REAL)dt, nb);
        }
        TURB_OUTPUT((const REAL (*)[BLOCK])s, (const REAL (*)[BLOCK])par, g, nb);
        for (int j = 0; j < 5; j++)
            for (int i = 0; i < nb; i++) state[j * n + i0 + i] = s[j][i];
        for (int j = 0; j < 3; j++)
            for (int i = 0; i < nb; i++) out[j * n + i0 + i] = g[j][i];
    }
}

#undef JF_TURBULENCE
/* TURB, TURB_PREPARE, TURB_NOISE, TURB_PARAMS, TURB_STEP, TURB_OUTPUT stay defined for jf_lane.h */
