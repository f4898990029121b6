/*
 * Sampled-data simulation kernel of the DOB/RFOB force-control loop
 * (Sariyildiz & Ohnishi, "An Adaptive Reaction Force Observer Design",
 * IEEE/ASME T-Mech 2014, Figs. 1, 3, 4).
 *
 * Plain C, no Python C-API: the shared object is loaded with ctypes by
 * rfob_cli/simkernel.py, which also holds a line-by-line pure-Python copy of
 * this loop (run_loop_python).  Any change here MUST be mirrored there; the
 * test suite compares the two to ~1e-12 relative.
 *
 * One controller sample k (period Ts) does, in this order:
 *   1. measure position  y = Q(x) + noise[k]   (Q: rounding to the encoder
 *      resolution, floor(x/q + 0.5) q; q = 0: off)
 *   2. velocity          ideal: vh = v (true, sampled)
 *                        else : vh = ev vh + (1 - ev) (y - y_prev) / Ts
 *      (triangle-hold / ramp-invariant equivalent of g_v s/(s + g_v):
 *       exact when y is piecewise linear between samples)
 *   3. observer outputs  F_dis_hat  = qD - gD Mmn vh                  (Fig. 1)
 *                        F_load_hat = qR - gR Mhat vh - F_frc_hat(vh) (Fig. 3)
 *   4. mode              approach (position PD) until the first sample with
 *                        x >= x_env, then force control for good:
 *                        a_des = C_f (F_ref - F_load_hat)              (Fig. 4)
 *   5. current           I = (Mmn a_des + F_dis_hat) / KFn, |I| <= Imax
 *   6. observer states   exact ZOH of g/(s+g):
 *                        q <- e q + (1 - e) u, e = exp(-g Ts)
 *   7. plant             N sub-steps of semi-implicit (symplectic) Euler,
 *                        current held (ZOH):
 *                        M a = KF I - F_load(x, v) - kv v - kc tanh(v / vs)
 *                        v <- v + h a ; x <- x + h v ;  h = Ts / N
 *   8. divergence check  (|.| <= bound is false for NaN too)
 *
 * Subnormal numbers: in a settled run the filtered velocity decays to a
 * subnormal fixed point (~1e-323), and subnormal arithmetic costs ~100
 * cycles per operation (4x slower loop).  On x86-64 the kernel therefore
 * sets flush-to-zero / denormals-are-zero in MXCSR for the duration of the
 * call (restored on return; the register is per thread).  The pure-Python
 * loop keeps subnormals, so both agree to ~1e-307 absolute, not bitwise.
 */
#include <math.h>
#include <stddef.h>
#if defined(__SSE2__) || defined(__x86_64__) || defined(_M_X64)
#include <xmmintrin.h>
#define RFOB_HAVE_MXCSR 1
#endif

#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("fp-contract=off")
#endif

#define RFOB_KERNEL_VERSION 1

/* parameter vector layout (must match simkernel.py) */
enum {
    P_M = 0, P_KF, P_KV_FRC, P_KC_FRC, P_INV_VS,
    P_KENV, P_DENV, P_XENV, P_UNILATERAL,
    P_MMN, P_KFN, P_MHAT, P_KFHAT,
    P_GD, P_GR, P_ED, P_ER,
    P_IDEAL_V, P_EV, P_TS,
    P_CF, P_KV_HAT, P_KC_HAT, P_INV_VS_HAT,
    P_IMAX, P_KP, P_KVPOS, P_XTARGET, P_QUANT,
    P_SUBSTEPS, P_IMPACT_SAMPLES,
    P_XBOUND, P_VBOUND, P_IBOUND, P_FBOUND,
    P_COUNT
};

/* state vector layout: x, v, y_prev, vh, qD, qR, mode (0 approach, 1 force) */
enum { S_X = 0, S_V, S_YPREV, S_VH, S_QD, S_QR, S_MODE, S_COUNT };

/* output channel layout */
enum {
    O_T = 0, O_X, O_V, O_FREF, O_FLOAD, O_FHAT, O_FDIS, O_I, O_VHAT,
    O_COUNT
};

/* info layout */
enum {
    I_NDONE = 0, I_KCONTACT, I_REASON, I_IMPACT, I_IMPACT_K, I_VALUE,
    I_NONFINITE, I_COUNT
};

int rfob_kernel_version(void) { return RFOB_KERNEL_VERSION; }
int rfob_param_count(void) { return P_COUNT; }
int rfob_state_count(void) { return S_COUNT; }
int rfob_output_count(void) { return O_COUNT; }
int rfob_info_count(void) { return I_COUNT; }

/* tanh with a fast path: for |z| < 2^-28, tanh z = z (1 - z^2/3 + ...) and
 * z^2/3 < 2^-57, below half an ulp, so z itself is the double nearest to
 * tanh z.  In a settled contact v ~ 1e-17 m/s: this path skips libm. */
static inline double smooth_sign(double z)
{
    return fabs(z) < 3.7252902984619141e-09 ? z : tanh(z);
}

static inline double env_force(double x, double v, double xenv, double K,
                               double D, int unilateral)
{
    if (unilateral) {
        if (x < xenv) return 0.0;
        double f = D * v + K * (x - xenv);
        return f > 0.0 ? f : 0.0;
    }
    return D * v + K * (x - xenv);
}

/*
 * Run n controller samples.
 *   p     : parameters (P_COUNT doubles)
 *   state : S_COUNT doubles, initial state in, final state out
 *   ref   : n doubles, force reference indexed from the contact sample
 *   noise : n doubles added to the measured position, or NULL
 *   outs  : O_COUNT pointers to n-double arrays, each may be NULL
 *   info  : I_COUNT doubles out
 * Returns the number of samples completed (== n unless diverged).
 */
long rfob_run(const double *p, double *state, long n, const double *ref,
              const double *noise, double **outs, double *info)
{
    const double M = p[P_M], KF = p[P_KF];
    const double kvf = p[P_KV_FRC], kcf = p[P_KC_FRC], ivs = p[P_INV_VS];
    const double K = p[P_KENV], D = p[P_DENV], xenv = p[P_XENV];
    const int uni = p[P_UNILATERAL] != 0.0;
    const double Mmn = p[P_MMN], KFn = p[P_KFN], Mh = p[P_MHAT];
    const double KFh = p[P_KFHAT];
    const double gD = p[P_GD], gR = p[P_GR], eD = p[P_ED], eR = p[P_ER];
    const int ideal = p[P_IDEAL_V] != 0.0;
    const double ev = p[P_EV], Ts = p[P_TS], invTs = 1.0 / p[P_TS];
    const double Cf = p[P_CF], kvh = p[P_KV_HAT], kch = p[P_KC_HAT];
    const double ivsh = p[P_INV_VS_HAT];
    const double Imax = p[P_IMAX], KP = p[P_KP], KVp = p[P_KVPOS];
    const double xt = p[P_XTARGET], q = p[P_QUANT];
    const long N = (long)p[P_SUBSTEPS];
    const long W = (long)p[P_IMPACT_SAMPLES];
    const double XB = p[P_XBOUND], VB = p[P_VBOUND], IB = p[P_IBOUND];
    const double FB = p[P_FBOUND];
    const double h = Ts / (double)N;
    const double hM = h / M;
    const double gDM = gD * Mmn, gRM = gR * Mh;
    const double cD = 1.0 - eD, cR = 1.0 - eR, cv = 1.0 - ev;
    const int fric = kcf != 0.0;
    const int fric_hat = kch != 0.0;

    double *oT = outs ? outs[O_T] : NULL, *oX = outs ? outs[O_X] : NULL;
    double *oV = outs ? outs[O_V] : NULL, *oR = outs ? outs[O_FREF] : NULL;
    double *oL = outs ? outs[O_FLOAD] : NULL, *oH = outs ? outs[O_FHAT] : NULL;
    double *oD = outs ? outs[O_FDIS] : NULL, *oI = outs ? outs[O_I] : NULL;
    double *oW = outs ? outs[O_VHAT] : NULL;

    double x = state[S_X], v = state[S_V], yp = state[S_YPREV];
    double vh = state[S_VH], qD = state[S_QD], qR = state[S_QR];
    int mode = state[S_MODE] != 0.0;
    long kc = mode ? 0 : -1;
    double impact = 0.0;
    long impact_k = -1;
    long k;
    int reason = 0, nonfinite = 0;
    double bad = 0.0;
#ifdef RFOB_HAVE_MXCSR
    const unsigned int csr = _mm_getcsr();
    _mm_setcsr(csr | 0x8040u);   /* FTZ (bit 15) | DAZ (bit 6) */
#endif

    for (k = 0; k < n; ++k) {
        /* 1. measurement */
        double y = x;
        if (q > 0.0) y = floor(x / q + 0.5) * q;
        if (noise) y += noise[k];
        /* 2. velocity */
        if (ideal) {
            vh = v;
        } else {
            vh = ev * vh + cv * ((y - yp) * invTs);
        }
        yp = y;
        /* 3. observers */
        double Fdis = qD - gDM * vh;
        double Ffh = kvh * vh;
        if (fric_hat) Ffh += kch * smooth_sign(vh * ivsh);
        double Fhat = qR - gRM * vh - Ffh;
        /* 4. mode and desired acceleration */
        if (!mode && x >= xenv) {
            mode = 1;
            kc = k;
        }
        double fr = 0.0, ades;
        if (mode) {
            fr = ref[k - kc];
            ades = Cf * (fr - Fhat);
        } else {
            ades = KP * (xt - y) - KVp * vh;
        }
        /* 5. current */
        double I = (Mmn * ades + Fdis) / KFn;
        if (I > Imax) I = Imax;
        else if (I < -Imax) I = -Imax;
        /* 6. observer states */
        qD = eD * qD + cD * (KFn * I + gDM * vh);
        qR = eR * qR + cR * (KFh * I + gRM * vh);
        /* record */
        double Fl = env_force(x, v, xenv, K, D, uni);
        if (oT) oT[k] = (double)k * Ts;
        if (oX) oX[k] = x;
        if (oV) oV[k] = v;
        if (oR) oR[k] = fr;
        if (oL) oL[k] = Fl;
        if (oH) oH[k] = Fhat;
        if (oD) oD[k] = Fdis;
        if (oI) oI[k] = I;
        if (oW) oW[k] = vh;
        /* 7. plant */
        const double u = KF * I;
        const int in_window = (kc >= 0) && (k - kc < W);
        long j;
        for (j = 0; j < N; ++j) {
            double fl = env_force(x, v, xenv, K, D, uni);
            double ff = kvf * v;
            if (fric) ff += kcf * smooth_sign(v * ivs);
            if (in_window && fl > impact) {
                impact = fl;
                impact_k = k;
            }
            v = v + hM * (u - fl - ff);
            x = x + h * v;
        }
        /* 8. divergence */
        if (!(fabs(x) <= XB)) { reason = 1; bad = x; }
        else if (!(fabs(v) <= VB)) { reason = 2; bad = v; }
        else if (!(fabs(I) <= IB)) { reason = 3; bad = I; }
        else if (!(fabs(Fhat) <= FB)) { reason = 4; bad = Fhat; }
        else if (!(fabs(Fdis) <= FB)) { reason = 5; bad = Fdis; }
        else if (!(fabs(Fl) <= FB)) { reason = 6; bad = Fl; }
        if (reason) {
            nonfinite = !isfinite(bad);
            ++k;
            break;
        }
    }
#ifdef RFOB_HAVE_MXCSR
    _mm_setcsr(csr);
#endif
    state[S_X] = x; state[S_V] = v; state[S_YPREV] = yp; state[S_VH] = vh;
    state[S_QD] = qD; state[S_QR] = qR; state[S_MODE] = mode ? 1.0 : 0.0;
    if (info) {
        info[I_NDONE] = (double)k;
        info[I_KCONTACT] = (double)kc;
        info[I_REASON] = (double)reason;
        info[I_IMPACT] = impact;
        info[I_IMPACT_K] = (double)impact_k;
        info[I_VALUE] = bad;
        info[I_NONFINITE] = (double)nonfinite;
    }
    return k;
}
