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
 * The coefficients of steps 2-6 come from
 * rfob_cli.loop.discretization.controller_coefficients, the one source the
 * exporter (rfob export) reads too; that module documents the methods
 * (zoh, tustin, backward-euler, forward-euler).
 *
 * One controller sample k (period Ts) does, in this order:
 *   1. measure position  y = Q(x + noise[k])   (Q: rounding to the encoder
 *      resolution, floor(z/q + 0.5) q; q = 0: off; version 5: the noise
 *      before the quantiser, as an encoder or an ADC sees it)
 *   2. velocity          ideal: vh = v (true, sampled)
 *                        else : vh = av vh + bv (y - y_prev) / Ts
 *      (zoh: av = exp(-g_v Ts), bv = 1 - av, the triangle-hold /
 *       ramp-invariant equivalent of g_v s/(s + g_v))
 *   3. observer parts    uD0 = gD Mmn vh, uR0 = gR Mhat vh
 *      without I         Fdis0 = (qD + b0D uD0) - uD0                 (Fig. 1)
 *                        Fhat0 = (qR + b0R uR0) - uR0 - F_frc_hat(vh) - F_d_hat
 *                                                                      (Fig. 3)
 *                        (F_d_hat: the RFOB's constant-disturbance estimate
 *                        of eq. (42), e.g. gravity; version 3)
 *   4. mode              approach (position PD) until the first sample with
 *                        x >= x_env (and, with a position reference,
 *                        xref[k] >= x_env), then force control for good:
 *                        a_des = C_f (F_ref - F_load_hat)              (Fig. 4)
 *                        approach: a_des = KP (x_t - y) - KV vh with
 *                        x_t = xref[k] when a position-reference array is
 *                        given (version 3), else the constant x_target
 *   5. current           I = (Mmn a_des + F_dis_hat) / KFn, |I| <= Imax,
 *                        solved in closed form for the observers'
 *                        feedthrough b0 (no algebraic loop; version 4):
 *                        force: I = (Mmn Cf (F_ref - Fhat0) + Fdis0)/denF
 *                        approach: I = (Mmn a_des + Fdis0)/denA
 *                        then F_dis_hat = Fdis0 + b0D KFn I,
 *                        F_load_hat = Fhat0 + b0R KFhat I
 *   6. observer states   w = q + b0 u;  q <- a w + b1 u
 *                        (zoh: a = exp(-g Ts), b0 = 0, b1 = 1 - a)
 *   7. plant             N sub-steps of semi-implicit (symplectic) Euler,
 *                        current held (ZOH), the current commanded
 *                        `delay` samples earlier (delay line; version 4):
 *                        M a = (KF I + F_ext) - F_load(x, v) - kv v
 *                              - kc tanh(v / vs)
 *                        (F_ext: constant external force along +x, e.g.
 *                        gravity M g on a vertical axis whose +x points
 *                        down, towards the environment; version 3)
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

#define RFOB_KERNEL_VERSION 6
#define RFOB_MAX_DELAY 8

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
    P_FEXT, P_FDHAT,
    P_B0D, P_B1D, P_B0R, P_B1R, P_BV, P_DENF, P_DENA, P_DELAY,
    P_COUNT
};

/* state vector layout: x, v, y_prev, vh, qD, qR, mode (0 approach, 1 force),
 * then the delay line: the currents commanded 1 .. RFOB_MAX_DELAY samples ago */
enum { S_X = 0, S_V, S_YPREV, S_VH, S_QD, S_QR, S_MODE, S_DL,
       S_COUNT = S_DL + RFOB_MAX_DELAY };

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

/* One run: parameters unpacked once, state, per-sample scratch. */
typedef struct {
    double M, KF, kvf, kcf, ivs, K, D, xenv;
    double Mmn, KFn, Mh, KFh, gD, gR, eD, eR;
    double ev, Ts, invTs, Cf, kvh, kch, ivsh, Imax, KP, KVp, xt, q;
    double Fext, Fdh;
    double XB, VB, IB, FB, h, hM, gDM, gRM, cD, cR, cv;
    double b0D, b0R, denF, denA;
    long N, W;
    int delay;
    double dl[RFOB_MAX_DELAY];
    int uni, ideal, fric, fric_hat;
    const double *ref, *noise, *xref;
    double *o[O_COUNT];
    /* state */
    double x, v, yp, vh, qD, qR;
    int mode;
    long kc;
    double impact;
    long impact_k;
    /* per sample */
    double u, I, Fhat, Fdis, Fl;
    int in_window;
    /* outcome */
    int reason, nonfinite;
    double bad;
    long ndone;
} run_t;

static void run_init(run_t *r, const double *p, const double *state,
                     const double *ref, const double *noise,
                     const double *xref, double **outs)
{
    int i;
    r->M = p[P_M]; r->KF = p[P_KF];
    r->kvf = p[P_KV_FRC]; r->kcf = p[P_KC_FRC]; r->ivs = p[P_INV_VS];
    r->K = p[P_KENV]; r->D = p[P_DENV]; r->xenv = p[P_XENV];
    r->uni = p[P_UNILATERAL] != 0.0;
    r->Mmn = p[P_MMN]; r->KFn = p[P_KFN]; r->Mh = p[P_MHAT];
    r->KFh = p[P_KFHAT];
    r->gD = p[P_GD]; r->gR = p[P_GR]; r->eD = p[P_ED]; r->eR = p[P_ER];
    r->ideal = p[P_IDEAL_V] != 0.0;
    r->ev = p[P_EV]; r->Ts = p[P_TS]; r->invTs = 1.0 / p[P_TS];
    r->Cf = p[P_CF]; r->kvh = p[P_KV_HAT]; r->kch = p[P_KC_HAT];
    r->ivsh = p[P_INV_VS_HAT];
    r->Imax = p[P_IMAX]; r->KP = p[P_KP]; r->KVp = p[P_KVPOS];
    r->xt = p[P_XTARGET]; r->q = p[P_QUANT];
    r->N = (long)p[P_SUBSTEPS];
    r->W = (long)p[P_IMPACT_SAMPLES];
    r->XB = p[P_XBOUND]; r->VB = p[P_VBOUND]; r->IB = p[P_IBOUND];
    r->FB = p[P_FBOUND];
    r->Fext = p[P_FEXT]; r->Fdh = p[P_FDHAT];
    r->h = r->Ts / (double)r->N;
    r->hM = r->h / r->M;
    r->gDM = r->gD * r->Mmn; r->gRM = r->gR * r->Mh;
    r->cD = p[P_B1D]; r->cR = p[P_B1R]; r->cv = p[P_BV];
    r->b0D = p[P_B0D]; r->b0R = p[P_B0R];
    r->denF = p[P_DENF]; r->denA = p[P_DENA];
    r->delay = (int)p[P_DELAY];
    if (r->delay < 0) r->delay = 0;
    if (r->delay > RFOB_MAX_DELAY) r->delay = RFOB_MAX_DELAY;
    for (i = 0; i < RFOB_MAX_DELAY; ++i) r->dl[i] = state[S_DL + i];
    r->fric = r->kcf != 0.0;
    r->fric_hat = r->kch != 0.0;
    r->ref = ref; r->noise = noise; r->xref = xref;
    for (i = 0; i < O_COUNT; ++i) r->o[i] = outs ? outs[i] : NULL;
    r->x = state[S_X]; r->v = state[S_V]; r->yp = state[S_YPREV];
    r->vh = state[S_VH]; r->qD = state[S_QD]; r->qR = state[S_QR];
    r->mode = state[S_MODE] != 0.0;
    r->kc = r->mode ? 0 : -1;
    r->impact = 0.0;
    r->impact_k = -1;
    r->reason = 0; r->nonfinite = 0; r->bad = 0.0; r->ndone = 0;
}

/* steps 1-6 of sample k and the record */
static inline void run_pre(run_t *r, long k)
{
    /* 1. measurement */
    double y = r->x;
    if (r->noise) y += r->noise[k];  /* the noise is the sensor's, before its quantiser (version 5) */
    if (r->q > 0.0) y = floor(y / r->q + 0.5) * r->q;
    /* 2. velocity */
    double vh;
    if (r->ideal) {
        vh = r->v;
    } else {
        vh = r->ev * r->vh + r->cv * ((y - r->yp) * r->invTs);
    }
    r->vh = vh;
    r->yp = y;
    /* 3. observers, without the current of this sample */
    double uD0 = r->gDM * vh, uR0 = r->gRM * vh;
    double Fdis = (r->qD + r->b0D * uD0) - uD0;
    double Ffh = r->kvh * vh;
    if (r->fric_hat) Ffh += r->kch * smooth_sign(vh * r->ivsh);
    double Fhat = (r->qR + r->b0R * uR0) - uR0 - Ffh - r->Fdh;
    /* 4. mode and desired acceleration */
    /* with a position reference the contact detector is armed only while
     * the reference is at or past the wall (a commanded approach): a
     * commanded retreat from contact stays in position control */
    if (!r->mode && r->x >= r->xenv
        && (!r->xref || r->xref[k] >= r->xenv)) {
        r->mode = 1;
        r->kc = k;
    }
    double fr = 0.0, ades, den;
    if (r->mode) {
        fr = r->ref[k - r->kc];
        ades = r->Cf * (fr - Fhat);
        den = r->denF;
    } else {
        double xt = r->xref ? r->xref[k] : r->xt;
        ades = r->KP * (xt - y) - r->KVp * vh;
        den = r->denA;
    }
    /* 5. current (closed form of the observers' feedthrough) */
    double I = (r->Mmn * ades + Fdis) / den;
    if (I > r->Imax) I = r->Imax;
    else if (I < -r->Imax) I = -r->Imax;
    Fdis = Fdis + r->b0D * (r->KFn * I);
    Fhat = Fhat + r->b0R * (r->KFh * I);
    /* 6. observer states */
    double uD = r->KFn * I + uD0, uR = r->KFh * I + uR0;
    r->qD = r->eD * (r->qD + r->b0D * uD) + r->cD * uD;
    r->qR = r->eR * (r->qR + r->b0R * uR) + r->cR * uR;
    /* record */
    double Fl = env_force(r->x, r->v, r->xenv, r->K, r->D, r->uni);
    if (r->o[O_T]) r->o[O_T][k] = (double)k * r->Ts;
    if (r->o[O_X]) r->o[O_X][k] = r->x;
    if (r->o[O_V]) r->o[O_V][k] = r->v;
    if (r->o[O_FREF]) r->o[O_FREF][k] = fr;
    if (r->o[O_FLOAD]) r->o[O_FLOAD][k] = Fl;
    if (r->o[O_FHAT]) r->o[O_FHAT][k] = Fhat;
    if (r->o[O_FDIS]) r->o[O_FDIS][k] = Fdis;
    if (r->o[O_I]) r->o[O_I][k] = I;
    if (r->o[O_VHAT]) r->o[O_VHAT][k] = vh;
    r->I = I; r->Fhat = Fhat; r->Fdis = Fdis; r->Fl = Fl;
    /* computation delay: the plant gets the current of sample k - delay */
    double Iapp = I;
    if (r->delay > 0) {
        int j;
        Iapp = r->dl[r->delay - 1];
        for (j = r->delay - 1; j > 0; --j) r->dl[j] = r->dl[j - 1];
        r->dl[0] = I;
    }
    r->u = r->KF * Iapp + r->Fext;
    r->in_window = (r->kc >= 0) && (k - r->kc < r->W);
}

/* 7. one plant sub-step on locals x, v, imp, impk (no stores to memory,
 * so two runs can be interleaved for instruction-level parallelism) */
#define RFOB_SUBSTEP(R, x, v, imp, impk, k) do {                          \
        double fl_ = env_force(x, v, (R)->xenv, (R)->K, (R)->D, (R)->uni); \
        double ff_ = (R)->kvf * v;                                        \
        if ((R)->fric) ff_ += (R)->kcf * smooth_sign(v * (R)->ivs);       \
        if ((R)->in_window && fl_ > imp) { imp = fl_; impk = (k); }        \
        v = v + (R)->hM * ((R)->u - fl_ - ff_);                           \
        x = x + (R)->h * v;                                               \
    } while (0)

static inline void run_plant(run_t *r, long k)
{
    double x = r->x, v = r->v, imp = r->impact;
    long impk = r->impact_k, j;
    for (j = 0; j < r->N; ++j) RFOB_SUBSTEP(r, x, v, imp, impk, k);
    r->x = x; r->v = v; r->impact = imp; r->impact_k = impk;
}

static inline void run_plant2(run_t *a, run_t *b, long k)
{
    double xa = a->x, va = a->v, ia = a->impact;
    double xb = b->x, vb = b->v, ib = b->impact;
    long ka = a->impact_k, kb = b->impact_k, j;
    for (j = 0; j < a->N; ++j) {
        RFOB_SUBSTEP(a, xa, va, ia, ka, k);
        RFOB_SUBSTEP(b, xb, vb, ib, kb, k);
    }
    a->x = xa; a->v = va; a->impact = ia; a->impact_k = ka;
    b->x = xb; b->v = vb; b->impact = ib; b->impact_k = kb;
}

/* 8. divergence check after sample k; returns the reason (0: none) */
static inline int run_post(run_t *r, long k)
{
    int reason = 0;
    double bad = 0.0;
    if (!(fabs(r->x) <= r->XB)) { reason = 1; bad = r->x; }
    else if (!(fabs(r->v) <= r->VB)) { reason = 2; bad = r->v; }
    else if (!(fabs(r->I) <= r->IB)) { reason = 3; bad = r->I; }
    else if (!(fabs(r->Fhat) <= r->FB)) { reason = 4; bad = r->Fhat; }
    else if (!(fabs(r->Fdis) <= r->FB)) { reason = 5; bad = r->Fdis; }
    else if (!(fabs(r->Fl) <= r->FB)) { reason = 6; bad = r->Fl; }
    r->ndone = k + 1;
    if (reason) {
        r->reason = reason;
        r->bad = bad;
        r->nonfinite = !isfinite(bad);
    }
    return reason;
}

static void run_span(run_t *r, long k0, long n)
{
    long k;
    for (k = k0; k < n; ++k) {
        run_pre(r, k);
        run_plant(r, k);
        if (run_post(r, k)) break;
    }
}

static void run_finish(const run_t *r, double *state, double *info)
{
    state[S_X] = r->x; state[S_V] = r->v; state[S_YPREV] = r->yp;
    state[S_VH] = r->vh; state[S_QD] = r->qD; state[S_QR] = r->qR;
    state[S_MODE] = r->mode ? 1.0 : 0.0;
    {
        int j;
        for (j = 0; j < RFOB_MAX_DELAY; ++j) state[S_DL + j] = r->dl[j];
    }
    if (info) {
        info[I_NDONE] = (double)r->ndone;
        info[I_KCONTACT] = (double)r->kc;
        info[I_REASON] = (double)r->reason;
        info[I_IMPACT] = r->impact;
        info[I_IMPACT_K] = (double)r->impact_k;
        info[I_VALUE] = r->bad;
        info[I_NONFINITE] = (double)r->nonfinite;
    }
}

#ifdef RFOB_HAVE_MXCSR
#define RFOB_FTZ_ON  const unsigned int csr_ = _mm_getcsr(); \
                     _mm_setcsr(csr_ | 0x8040u)  /* FTZ | DAZ */
#define RFOB_FTZ_OFF _mm_setcsr(csr_)
#else
#define RFOB_FTZ_ON  do { } while (0)
#define RFOB_FTZ_OFF do { } while (0)
#endif

/*
 * Run n controller samples.
 *   p     : parameters (P_COUNT doubles)
 *   state : S_COUNT doubles, initial state in, final state out
 *   ref   : n doubles, force reference indexed from the contact sample
 *   noise : n doubles added to the measured position, or NULL
 *   xref  : n doubles, position reference of the approach mode (replaces
 *           the constant x_target), or NULL
 *   outs  : O_COUNT pointers to n-double arrays, each may be NULL
 *   info  : I_COUNT doubles out
 * Returns the number of samples completed (== n unless diverged).
 */
long rfob_run(const double *p, double *state, long n, const double *ref,
              const double *noise, const double *xref, double **outs,
              double *info)
{
    run_t r;
    RFOB_FTZ_ON;
    run_init(&r, p, state, ref, noise, xref, outs);
    run_span(&r, 0, n);
    run_finish(&r, state, info);
    RFOB_FTZ_OFF;
    return r.ndone;
}

/*
 * Run m independent runs of n samples sharing one reference.
 *   P     : m x P_COUNT parameters       S    : m x S_COUNT states (in/out)
 *   noise : m x n, or NULL               outs : m x O_COUNT pointers
 *   xref  : n (shared position reference), or NULL
 *   info  : m x I_COUNT
 * Runs are advanced two at a time in lock-step (their plant sub-steps
 * interleaved: the loop is latency-bound, two independent dependency chains
 * nearly double the throughput of a core).  Each run's arithmetic is exactly
 * that of rfob_run, so results are bit-identical to m single calls.
 * Returns the total number of samples completed.
 */
long rfob_run_batch(long m, const double *P, double *S, long n,
                    const double *ref, const double *noise,
                    const double *xref, double **outs, double *info)
{
    long i, total = 0;
    RFOB_FTZ_ON;
    for (i = 0; i + 1 < m; i += 2) {
        run_t a, b;
        long k;
        run_init(&a, P + i * P_COUNT, S + i * S_COUNT, ref,
                 noise ? noise + i * n : NULL, xref, outs + i * O_COUNT);
        run_init(&b, P + (i + 1) * P_COUNT, S + (i + 1) * S_COUNT, ref,
                 noise ? noise + (i + 1) * n : NULL, xref,
                 outs + (i + 1) * O_COUNT);
        if (a.N == b.N) {
            for (k = 0; k < n; ++k) {
                run_pre(&a, k);
                run_pre(&b, k);
                run_plant2(&a, &b, k);
                int ra = run_post(&a, k);
                int rb = run_post(&b, k);
                if (ra || rb) { ++k; break; }
            }
        } else {
            k = 0;
        }
        if (!a.reason && k < n) run_span(&a, k, n);
        if (!b.reason && k < n) run_span(&b, k, n);
        run_finish(&a, S + i * S_COUNT, info + i * I_COUNT);
        run_finish(&b, S + (i + 1) * S_COUNT, info + (i + 1) * I_COUNT);
        total += a.ndone + b.ndone;
    }
    if (i < m) {
        run_t a;
        run_init(&a, P + i * P_COUNT, S + i * S_COUNT, ref,
                 noise ? noise + i * n : NULL, xref, outs + i * O_COUNT);
        run_span(&a, 0, n);
        run_finish(&a, S + i * S_COUNT, info + i * I_COUNT);
        total += a.ndone;
    }
    RFOB_FTZ_OFF;
    return total;
}

/*
 * Identification filter of rfob_cli.identification / rfob_cli.adaptive:
 * `order` cascaded sections y_k = e y_{k-1} + ((1 - e) x_k), each started
 * at rest (y_{-1} = 0), applied to every column of the row-major n x c
 * array x; result in y (may alias x).  Same operations, in the same order,
 * as the direct recursion (the numpy block evaluation of
 * numerics.filters.lowpass agrees to ~1e-13 relative).
 */
void rfob_lowpass(const double *x, double *y, long n, long c, double e,
                  int order)
{
    long i, j;
    int s;
    const double ce = 1.0 - e;
    double acc[8 * 16];
    if (y != x)
        for (i = 0; i < n * c; ++i) y[i] = x[i];
    if (order <= 8 && c <= 16) {
        /* one pass over the rows, all sections and columns at once
         * (cache-friendly; the same operations per element) */
        for (i = 0; i < order * c; ++i) acc[i] = 0.0;
        for (i = 0; i < n; ++i) {
            double *row = y + i * c;
            for (j = 0; j < c; ++j) {
                double z = row[j];
                for (s = 0; s < order; ++s) {
                    double *a = acc + s * c + j;
                    *a = e * *a + ce * z;
                    z = *a;
                }
                row[j] = z;
            }
        }
        return;
    }
    for (s = 0; s < order; ++s) {
        for (j = 0; j < c; ++j) {
            double a = 0.0;
            for (i = 0; i < n; ++i) {
                a = e * a + ce * y[i * c + j];
                y[i * c + j] = a;
            }
        }
    }
}

/*
 * The block evaluation of rfob_cli.numerics.filters.recursive_filter
 * (y_k = a y_{k-1} + x_k, y_{-1} = y0), one sample at a time with its very
 * operations: within block j (L samples, k = position in the block)
 * S_k = S_{k-1} + x_k a^-k (S_0 = x_0 a^0), y_k = (S_k + a c_j) a^k, and
 * c_{j+1} = a^L c_j + S_{L-1} a^(L-1); the weights up = a^-k, down = a^k
 * and a^L come from numerics.filters.block_plan (numpy's exp), so the
 * result equals the numpy evaluation bit for bit.  a = 1: y = cumsum(x) + y0.
 */
typedef struct {
    double S, c, y0;
} blockf_t;

/* one sample: k = t mod L (a < 1) or t (a = 1), computed once by the caller */
static inline double blockf_step(blockf_t *f, double x, long k, double a, long L,
                                 const double *up, const double *down, double aL)
{
    double y;
    if (a == 1.0) {
        f->S = k == 0 ? x : f->S + x;
        return f->S + f->y0;
    }
    f->S = k == 0 ? x * up[0] : f->S + x * up[k];
    y = (f->S + a * f->c) * down[k];
    if (k == L - 1)
        f->c = aL * f->c + f->S * down[L - 1];
    return y;
}

/*
 * numerics.filters.recursive_filter(x, a, y0) of one series, bit for bit
 * (y may alias x); L, up, down, aL: block_plan(n, a), 0 < a <= 1.
 */
void rfob_recursive_block(const double *x, double *y, long n, double a, double y0, long L,
                          const double *up, const double *down, double aL)
{
    blockf_t f;
    long i, k = 0;
    f.S = 0.0;
    f.c = f.y0 = y0;
    for (i = 0; i < n; ++i) {
        y[i] = blockf_step(&f, x[i], a == 1.0 ? i : k, a, L, up, down, aL);
        if (++k == L)
            k = 0;
    }
}

/*
 * numerics.filters.lowpass(x, ..., at_rest=True) bit for bit: `order`
 * sections y <- block filter of ((1 - e) y) with a = e, y0 = 0, over every
 * column of the row-major n x c array x (result in y, may alias x); L, up,
 * down, aL: block_plan(n, e).  Returns -1 (nothing done) for order > 8 or
 * c > 16.
 */
int rfob_lowpass_block(const double *x, double *y, long n, long c, double e, int order,
                       long L, const double *up, const double *down, double aL)
{
    blockf_t f[8 * 16];
    const double ce = 1.0 - e;
    long i, j, k;
    int s;
    if (order > 8 || c > 16 || order < 0 || !(e > 0.0 && e < 1.0))
        return -1;
    for (i = 0; i < order * c; ++i) {
        f[i].S = f[i].c = f[i].y0 = 0.0;
    }
    for (i = 0, k = 0; i < n; ++i) {
        for (j = 0; j < c; ++j) {
            double z = x[i * c + j];
            for (s = 0; s < order; ++s)
                z = blockf_step(&f[s * c + j], ce * z, k, e, L, up, down, aL);
            y[i * c + j] = z;
        }
        if (++k == L)
            k = 0;
    }
    return 0;
}

/*
 * Recursive least squares with forgetting and projection, eqs. (43)-(44) /
 * (46)-(47): the C twin of
 * rfob_cli.identification.identify.recursive_least_squares (its numpy
 * block evaluation is the fallback and the reference; the test suite
 * compares the two to ~1e-12 relative).  One pass over the samples, the
 * same recursion in the same coordinates:
 *
 *   R_t = mu R_{t-1} + r_t r_t^T,  B_t = mu B_{t-1} + r_t y_t   (primed,
 *         normalised regressors r = rho G^-1, formed here sample by sample;
 *         R_{-1} = r_prior I, B_{-1} = b0)
 *   P_t = R_t^-1 by Cholesky (the operations of _spd_inverse, smallest
 *         relative pivot in pivot[t])
 *   block mode:      delta_t = Gi (P_t B_t) + Gi (P_t d) mu^(t-s)
 *                    (d = R_s G theta_s - B_s after the last sequential
 *                    stretch ending at s; 0 before any event); where the
 *                    projection acts, project and switch to
 *   sequential mode: eq. (43) itself, K_t = Gi P_t r_t,
 *                    delta_t = delta_{t-1} + K_t (y_t - rho_t . delta_{t-1}),
 *                    projected; back to block mode after RFOB_RLS_QUIET
 *                    event-free steps.
 *
 * mode: 0 conditional, 1 freeze, 2 clip, 3 none, 4 literal
 * (identify.PROJECTIONS).  rho: n x p, entry (t, j) at rho[t * rs + j * cs] (a
 * column-major matrix is read where it is, without a copy), est: n x p,
 * events: n x p (0/1).  Rfin, Pfin: the final R_t and P_t (p x p, primed).
 * Returns the number of sequential steps, -1 for p outside 1..RFOB_RLS_MAXP.
 */
#define RFOB_RLS_MAXP 8
#define RFOB_RLS_QUIET 24

/* _spd_inverse of one matrix: R lower triangle (full p x p storage), out
 * the inverse (full, symmetric); returns the smallest relative pivot. */
static double spd_inverse(const double *R, double *out, int p)
{
    double L[RFOB_RLS_MAXP * RFOB_RLS_MAXP], M[RFOB_RLS_MAXP * RFOB_RLS_MAXP];
    double Linv[RFOB_RLS_MAXP];
    double worst = 0.0;
    int i, j, k;
    for (j = 0; j < p; ++j) {
        double sq = R[j * p + j], rel, ljj, inv;
        for (k = 0; k < j; ++k)
            sq -= L[j * p + k] * L[j * p + k];
        rel = sq / R[j * p + j];
        if (!isfinite(rel))
            rel = 0.0;
        worst = (j == 0 || rel < worst) ? rel : worst;
        if (sq < 1e-300)
            sq = 1e-300;
        ljj = sqrt(sq);
        L[j * p + j] = ljj;
        inv = Linv[j] = 1.0 / ljj;
        for (i = j + 1; i < p; ++i) {
            double v = R[i * p + j];
            for (k = 0; k < j; ++k)
                v -= L[i * p + k] * L[j * p + k];
            v *= inv;
            L[i * p + j] = v;
        }
    }
    for (i = 0; i < p; ++i) {
        M[i * p + i] = Linv[i];  /* 1.0 / L[i * p + i] */
        for (j = i - 1; j >= 0; --j) {
            double v = L[i * p + j] * M[j * p + j];
            for (k = j + 1; k < i; ++k)
                v += L[i * p + k] * M[k * p + j];
            v *= -M[i * p + i];
            M[i * p + j] = v;
        }
    }
    for (i = 0; i < p; ++i)
        for (j = 0; j <= i; ++j) {
            double v = M[i * p + i] * M[i * p + j];
            for (k = i + 1; k < p; ++k)
                v += M[k * p + i] * M[k * p + j];
            out[i * p + j] = v;
            out[j * p + i] = v;
        }
    return worst;
}

/* y = A x (p x p, row-major) */
static void matvec(const double *A, const double *x, double *y, int p)
{
    int i, j;
    for (i = 0; i < p; ++i) {
        double acc = A[i * p] * x[0];
        for (j = 1; j < p; ++j)
            acc += A[i * p + j] * x[j];
        y[i] = acc;
    }
}

/* The "conditional" projection (identify._conditional_freeze_py): freeze
 * the components whose update leaves [lo, hi], re-solve the others given
 * the frozen ones in the metric of R (theta coordinates, full p x p). */
static void conditional_freeze(const double *prev, const double *cand, const double *lo,
                               const double *hi, const double *R, double *out,
                               unsigned char *frozen, int p)
{
    int it, i, j, c, r, q;
    for (i = 0; i < p; ++i) {
        frozen[i] = 0;
        out[i] = cand[i];
    }
    for (it = 0; it < p; ++it) {
        int fixed[RFOB_RLS_MAXP], freei[RFOB_RLS_MAXP], nf = 0, m = 0, any = 0, singular = 0;
        double a[RFOB_RLS_MAXP * RFOB_RLS_MAXP], b[RFOB_RLS_MAXP], d[RFOB_RLS_MAXP];
        unsigned char outm[RFOB_RLS_MAXP];
        for (i = 0; i < p; ++i) {
            outm[i] = !frozen[i] && (out[i] < lo[i] || out[i] > hi[i]);
            any |= outm[i];
        }
        if (!any)
            break;
        for (i = 0; i < p; ++i)
            if (outm[i])
                frozen[i] = 1;
        for (i = 0; i < p; ++i) {
            if (frozen[i])
                fixed[nf++] = i;
            else
                freei[m++] = i;
        }
        for (i = 0; i < p; ++i)
            out[i] = cand[i];
        for (j = 0; j < nf; ++j)
            out[fixed[j]] = prev[fixed[j]];
        if (!m)
            continue;
        for (r = 0; r < m; ++r) {
            double acc = 0.0;  /* Python's sum() starts at int 0 */
            for (q = 0; q < m; ++q)
                a[r * m + q] = R[freei[r] * p + freei[q]];
            for (j = 0; j < nf; ++j) {
                int k = fixed[j];
                acc += R[freei[r] * p + k] * (prev[k] - cand[k]);
            }
            b[r] = acc;
        }
        for (c = 0; c < m; ++c) {  /* Gaussian elimination (SPD: no pivoting) */
            double piv = a[c * m + c];
            if (!(piv > 0.0)) {
                singular = 1;  /* R_FF singular: plain freeze */
                break;
            }
            for (r = c + 1; r < m; ++r) {
                double f = a[r * m + c] / piv;
                if (f != 0.0) {
                    for (q = c; q < m; ++q)
                        a[r * m + q] -= f * a[c * m + q];
                    b[r] -= f * b[c];
                }
            }
        }
        if (singular)
            continue;
        for (c = m - 1; c >= 0; --c) {
            double acc = b[c];
            for (q = c + 1; q < m; ++q)
                acc -= a[c * m + q] * d[q];
            d[c] = acc / a[c * m + c];
        }
        for (c = 0; c < m; ++c)
            out[freei[c]] = cand[freei[c]] - d[c];
    }
}

/* theta coordinates: Rth = G^T R G (full p x p) */
static void info_theta(const double *G, const double *R, double *Rth, int p)
{
    double T[RFOB_RLS_MAXP * RFOB_RLS_MAXP];
    int i, j, k;
    for (k = 0; k < p; ++k)      /* T = R G */
        for (j = 0; j < p; ++j) {
            double acc = 0.0;
            for (i = 0; i < p; ++i)
                acc += R[k * p + i] * G[i * p + j];
            T[k * p + j] = acc;
        }
    for (i = 0; i < p; ++i)
        for (j = 0; j < p; ++j) {
            double acc = 0.0;
            for (k = 0; k < p; ++k)
                acc += G[k * p + i] * T[k * p + j];
            Rth[i * p + j] = acc;
        }
}

/* one projection step of `mode` at a sample; returns whether it acted */
static int project(int mode, const double *prev, double *cand, const double *lo,
                   const double *hi, const double *G, const double *R,
                   unsigned char *ev, int p)
{
    int i, act = 0;
    for (i = 0; i < p; ++i)
        ev[i] = 0;
    if (mode == 0) {
        double Rth[RFOB_RLS_MAXP * RFOB_RLS_MAXP], out[RFOB_RLS_MAXP];
        for (i = 0; i < p; ++i)
            act |= cand[i] < lo[i] || cand[i] > hi[i];
        if (!act)
            return 0;
        info_theta(G, R, Rth, p);
        conditional_freeze(prev, cand, lo, hi, Rth, out, ev, p);
        for (i = 0; i < p; ++i)
            cand[i] = out[i];
    } else if (mode == 1) {
        for (i = 0; i < p; ++i)
            if (cand[i] < lo[i] || cand[i] > hi[i]) {
                cand[i] = prev[i];
                ev[i] = 1;
                act = 1;
            }
    } else if (mode == 2) {
        for (i = 0; i < p; ++i) {
            if (cand[i] < lo[i]) {
                cand[i] = lo[i];
                ev[i] = act = 1;
            } else if (cand[i] > hi[i]) {
                cand[i] = hi[i];
                ev[i] = act = 1;
            }
        }
    } else if (mode == 4) {
        for (i = 0; i < p; ++i)
            if (prev[i] <= lo[i] || prev[i] >= hi[i]) {
                if (cand[i] != prev[i])
                    ev[i] = 1;
                cand[i] = prev[i];
                act = 1;
            }
    }
    return act;
}

long rfob_rls_strided(long n, int p, const double *rho, long rs, long cs, const double *y, double mu,
              double r_prior, const double *b0, const double *G, const double *Gi, const double *lo,
              const double *hi, const double *theta0, int mode, long L, const double *up,
              const double *down, double aL, const double *powtab, double *est,
              unsigned char *events, double *pivot, double *Rfin, double *Pfin)
{
    double R[RFOB_RLS_MAXP * RFOB_RLS_MAXP], P[RFOB_RLS_MAXP * RFOB_RLS_MAXP];
    double B[RFOB_RLS_MAXP], W[RFOB_RLS_MAXP], r[RFOB_RLS_MAXP];
    double theta[RFOB_RLS_MAXP], delta[RFOB_RLS_MAXP], tmp[RFOB_RLS_MAXP];
    double cand[RFOB_RLS_MAXP], cor[RFOB_RLS_MAXP];
    blockf_t fR[RFOB_RLS_MAXP * RFOB_RLS_MAXP], fB[RFOB_RLS_MAXP];
    long t, s = -1, steps = 0, block = 64, a1, k = 0;
    int i, j, seq = 0, quiet = 0, have_delta = 0;
    if (p < 1 || p > RFOB_RLS_MAXP || !(mu > 0.0 && mu <= 1.0))
        return -1;
    for (i = 0; i < p; ++i) {
        for (j = 0; j < p; ++j) {
            fR[i * p + j].S = fR[i * p + j].c = 0.0;
            fR[i * p + j].y0 = fR[i * p + j].c = i == j ? r_prior : 0.0;
        }
        fB[i].S = 0.0;
        fB[i].y0 = fB[i].c = b0[i];
        theta[i] = theta0[i];
        delta[i] = 0.0;
    }
    a1 = n < block ? n : block;            /* the first block [0, a1) */
    for (t = 0; t < n; ++t) {
        const double *rh = rho + t * rs;
        double *e = est + t * p;
        unsigned char *ev = events + t * p;
        for (i = 0; i < p; ++i) {          /* r = rho_t G^-1 (identify._normalised) */
            double acc = 0.0;
            for (j = 0; j < p; ++j)
                if (Gi[j * p + i] != 0.0)
                    acc += rh[j * cs] * Gi[j * p + i];
            r[i] = acc;
        }
        for (i = 0; i < p; ++i) {
            for (j = 0; j <= i; ++j)
                R[i * p + j] = blockf_step(&fR[i * p + j], r[i] * r[j], mu == 1.0 ? t : k, mu, L,
                                           up, down, aL);
            B[i] = blockf_step(&fB[i], r[i] * y[t], mu == 1.0 ? t : k, mu, L, up, down, aL);
        }
        if (++k == L)
            k = 0;
        for (i = 0; i < p; ++i)
            for (j = i + 1; j < p; ++j)
                R[i * p + j] = R[j * p + i];
        pivot[t] = spd_inverse(R, P, p);
        for (i = 0; i < p; ++i)
            ev[i] = 0;
        if (!seq) {
            matvec(P, B, W, p);
            matvec(Gi, W, cand, p);
            if (mode == 3) {
                for (i = 0; i < p; ++i)
                    e[i] = cand[i];
                continue;
            }
            if (have_delta) {              /* the decaying effect of the last event */
                matvec(P, delta, tmp, p);
                for (i = 0; i < p; ++i)
                    tmp[i] *= powtab[t - s];
                matvec(Gi, tmp, cor, p);
                for (i = 0; i < p; ++i)
                    cand[i] += cor[i];
            }
            if (project(mode, theta, cand, lo, hi, G, R, ev, p)) {
                seq = 1;                   /* step eq. (43) from the next sample */
                quiet = 0;
            }
            for (i = 0; i < p; ++i)
                e[i] = theta[i] = cand[i];
            if (!seq && t == a1 - 1) {     /* an event-free block: rebase */
                double d = pow(mu, (double)(a1 - 1 - s));
                have_delta = 0;
                for (i = 0; i < p; ++i) {
                    delta[i] = delta[i] * d;
                    have_delta |= delta[i] != 0.0;
                }
                s = a1 - 1;
                block = block * 2 < (1L << 16) ? block * 2 : (1L << 16);
                a1 = s + 1 + block < n ? s + 1 + block : n;
            }
        } else {
            double err = y[t];
            matvec(P, r, tmp, p);
            matvec(Gi, tmp, W, p);      /* the gain K_t */
            for (i = 0; i < p; ++i)
                err -= rh[i * cs] * theta[i];
            for (i = 0; i < p; ++i)
                cand[i] = theta[i] + W[i] * err;
            quiet = project(mode, theta, cand, lo, hi, G, R, ev, p) ? 0 : quiet + 1;
            for (i = 0; i < p; ++i)
                e[i] = theta[i] = cand[i];
            ++steps;
            if (quiet >= RFOB_RLS_QUIET) {  /* back to block mode */
                seq = 0;
                s = t;
                matvec(G, theta, tmp, p);
                matvec(R, tmp, delta, p);
                have_delta = 0;
                for (i = 0; i < p; ++i) {
                    delta[i] -= B[i];
                    have_delta |= delta[i] != 0.0;
                }
                block = 64;
                a1 = s + 1 + block < n ? s + 1 + block : n;
            }
        }
    }
    for (i = 0; i < p * p; ++i) {
        Rfin[i] = R[i];
        Pfin[i] = P[i];
    }
    return steps;
}

/*
 * Motion-log CSV body reader of rfob_cli.identification.logs.read_log (its
 * numpy.loadtxt path is the fallback and names every defect).  Reads the
 * rows after the header line; returns their number, or -1 whenever the
 * body is anything but plain (the caller then takes the numpy path, so a
 * defect is always reported by that one path):
 *
 *   lines end in \n or \r\n; an empty line or one starting with '#' is
 *   skipped; any other byte below 0x20 (but tab; a lone \r too) or above
 *   0x7e, a '#' inside a row, a row
 *   without exactly ncol cells (sep: ',' or ';'; 0: runs of blanks), a
 *   numeric cell that is not [+-]digits[.digits][(e|E)[+-]digits]
 *   (blanks around it allowed; nan, inf, empty: -1), a phase cell other
 *   than free/0/contact/1 (any case, noncontact, non-contact), more than
 *   cap rows, or a decimal point of the C locale other than '.'.
 *
 * Numbers: exact when the digits fit 2^53 and the power of ten is at most
 * 22 (one correctly rounded multiplication or division, Clinger's fast
 * path), else strtod (correctly rounded in glibc, as Python's float()).
 * data: nnum rows of `stride` entries (column k of the numeric columns
 * numcols[k], time last; at most cap rows are read); phase: 0 free, 1
 * contact (phasecol >= 0); lines: the 1-based line number of each row,
 * counted from line0 for the first line of buf.  Lines are independent:
 * a body cut after a \n is read in parts (kernel.parse_csv_rows, two
 * threads) with the same result.
 */
#include <stdlib.h>
#include <string.h>
#include <locale.h>

static const double pow10_exact[23] = {
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12,
    1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};

/* parse [b, e) (blanks stripped by the caller) as a decimal; 0 on failure */
static int parse_decimal(const char *b, const char *e, double *out)
{
    const char *q = b;
    unsigned long long mant = 0;
    int neg = 0, digits = 0, sig = 0, frac = 0, expo = 0, eneg = 0, edig = 0, dropped = 0;
    long scale;
    if (q < e && (*q == '+' || *q == '-'))
        neg = *q++ == '-';
    for (; q < e && *q >= '0' && *q <= '9'; ++q, ++digits) {
        if (sig < 19) {
            if (mant || *q != '0')
                ++sig;
            mant = mant * 10 + (unsigned long long)(*q - '0');
        } else {
            ++dropped;
        }
    }
    if (q < e && *q == '.') {
        for (++q; q < e && *q >= '0' && *q <= '9'; ++q, ++digits) {
            if (sig < 19) {
                if (mant || *q != '0')
                    ++sig;
                mant = mant * 10 + (unsigned long long)(*q - '0');
                ++frac;
            } else {
                dropped = 1000;  /* beyond the fast path */
            }
        }
    }
    if (!digits)
        return 0;
    if (q < e && (*q == 'e' || *q == 'E')) {
        ++q;
        if (q < e && (*q == '+' || *q == '-'))
            eneg = *q++ == '-';
        for (; q < e && *q >= '0' && *q <= '9'; ++q, ++edig)
            if (expo < 100000)
                expo = expo * 10 + (*q - '0');
        if (!edig)
            return 0;
    }
    if (q != e)
        return 0;
    scale = (long)(eneg ? -expo : expo) - frac + dropped;
    if (!dropped && mant <= (1ULL << 53) && scale >= -22 && scale <= 22) {
        double v = (double)mant;
        v = scale >= 0 ? v * pow10_exact[scale] : v / pow10_exact[-scale];
        *out = neg ? -v : v;
        return 1;
    } else {
        char tmp[128];
        size_t len = (size_t)(e - b);
        char *end;
        if (len >= sizeof tmp)
            return 0;
        memcpy(tmp, b, len);
        tmp[len] = '\0';
        *out = strtod(tmp, &end);
        return end == tmp + len;
    }
}

static int label_is(const char *b, const char *e, const char *word)
{
    size_t n = strlen(word);
    size_t i;
    if ((size_t)(e - b) != n)
        return 0;
    for (i = 0; i < n; ++i) {
        char c = b[i];
        if (c >= 'A' && c <= 'Z')
            c = (char)(c - 'A' + 'a');
        if (c != word[i])
            return 0;
    }
    return 1;
}

long rfob_parse_csv(const char *buf, long len, int sep, int ncol, int nnum,
                    const int *numcols, int phasecol, long line0, long cap, long stride,
                    double *data, signed char *phase, long *lines)
{
    const char *p = buf, *end = buf + len;
    long line = line0, rows = 0;
    int role[256];
    int j;
    struct lconv *lc = localeconv();
    if (lc && lc->decimal_point && strcmp(lc->decimal_point, ".") != 0)
        return -1;
    if (ncol < 1 || ncol > 256)
        return -1;
    for (j = 0; j < ncol; ++j)
        role[j] = -1;
    for (j = 0; j < nnum; ++j) {
        if (numcols[j] < 0 || numcols[j] >= ncol)
            return -1;
        role[numcols[j]] = j;
    }
    if (phasecol >= ncol)
        return -1;
    if (phasecol >= 0)
        role[phasecol] = -2;
    while (p < end) {
        const char *ls = p, *le = memchr(p, '\n', (size_t)(end - p)), *q;
        unsigned bad = 0, hash = 0;
        int col = 0;
        if (!le)
            le = end;
        p = le < end ? le + 1 : end;        /* the next line */
        if (le > ls && le[-1] == '\r')      /* \r\n */
            --le;
        for (q = ls; q < le; ++q) {         /* bytes: printable ASCII or tab */
            unsigned char c = (unsigned char)*q;
            bad |= (unsigned char)(c - 0x20) > 0x5e;
            hash |= c == '#';
        }
        if (bad)
            for (q = ls; q < le; ++q)
                if ((unsigned char)(*q - 0x20) > 0x5e && *q != '\t')
                    return -1;              /* a lone \r, a control or non-ASCII byte */
        if (le == ls || *ls == '#') {       /* empty or comment line: skipped */
            ++line;
            continue;
        }
        if (hash || rows >= cap)
            return -1;
        q = ls;
        for (;;) {                          /* the cells */
            const char *cb, *ce;
            if (sep) {
                cb = q;
                ce = memchr(q, sep, (size_t)(le - q));
                if (!ce)
                    ce = le;
                q = ce + 1;
            } else {
                while (q < le && (*q == ' ' || *q == '\t'))
                    ++q;
                if (q == le)
                    break;
                cb = q;
                while (q < le && *q != ' ' && *q != '\t')
                    ++q;
                ce = q;
            }
            if (col >= ncol)
                return -1;
            if (role[col] != -1) {
                while (cb < ce && (*cb == ' ' || *cb == '\t'))
                    ++cb;
                while (ce > cb && (ce[-1] == ' ' || ce[-1] == '\t'))
                    --ce;
                if (role[col] >= 0) {
                    double v;
                    if (!parse_decimal(cb, ce, &v))
                        return -1;
                    data[(long)role[col] * stride + rows] = v;
                } else if (label_is(cb, ce, "free") || label_is(cb, ce, "0") ||
                           label_is(cb, ce, "noncontact") || label_is(cb, ce, "non-contact")) {
                    phase[rows] = 0;
                } else if (label_is(cb, ce, "contact") || label_is(cb, ce, "1")) {
                    phase[rows] = 1;
                } else {
                    return -1;
                }
            }
            ++col;
            if (sep && q > le)
                break;
        }
        if (col != ncol)
            return -1;
        lines[rows++] = line++;
    }
    return rows;
}

/* ------------------------------------------------------------------------
 * JSON numbers: Python's repr of a double, in bulk (rfob_format_doubles).
 *
 * repr() is the shortest decimal that reads back to the same double (the
 * nearest one among the shortest).  For p = 15, 16, 17 significant digits
 * this computes the correctly rounded p-digit decimal D of x = m 2^e
 * exactly in 128-bit integers (x 10^q = m 5^q 2^(e+q), q = p - 1 - E10)
 * and keeps the first that reads back: |D - x 10^q| within half an ulp
 * of x scaled the same way (ties to even, as strtod), from the remainder
 * of the rounding.  If a decimal of k <= 15 digits reads back, the
 * 15-digit rounding is it padded with zeros; if a 16-digit one does, the
 * 16-digit rounding does too (the nearest), except where the interval is
 * asymmetric (m = 2^52): those values, exact ties, subnormals and
 * magnitudes outside about [1e-27, 1e27] are left to Python (written as
 * one byte 0x01 and listed in fail[]).  The layout is repr's: exponent
 * form when the decimal point is at <= -4 or > 16 ("1e-05", "1.5e+16"),
 * else positional with at least one digit after the point ("0.0001",
 * "123.0").  Non-finite values are written as null (strict JSON).
 * ------------------------------------------------------------------------ */
#if defined(__SIZEOF_INT128__)
#include <stdint.h>
#include <string.h>
typedef unsigned __int128 u128;

static uint64_t pow5_tab[28];
static uint64_t pow10_tab[20];
static int fmt_ready = 0;

static void fmt_init(void)
{
    int i;
    pow5_tab[0] = 1;
    for (i = 1; i < 28; ++i) pow5_tab[i] = pow5_tab[i - 1] * 5u;
    pow10_tab[0] = 1;
    for (i = 1; i < 20; ++i) pow10_tab[i] = pow10_tab[i - 1] * 10u;
    fmt_ready = 1;
}

static inline int bitlen128(u128 v)
{
    uint64_t hi = (uint64_t)(v >> 64), lo = (uint64_t)v;
    if (hi) return 128 - __builtin_clzll(hi);
    return lo ? 64 - __builtin_clzll(lo) : 0;
}

/* D = round-half-even(m 2^e 10^q); *fits: D within half an ulp (lower half
 * width halved when asym); returns 0, 1 on an exact tie, -1 unsupported. */
static int round_scaled(uint64_t m, int e, int q, int asym, uint64_t *D, uint64_t *F, int *fits)
{
    u128 num, den, quo, rem, h, twice;
    int ep = e + q, down;
    if (q > 27 || q < -27) return -1;
    if (q >= 0) { num = (u128)m * pow5_tab[q]; den = 1; h = pow5_tab[q]; }
    else { num = m; den = pow5_tab[-q]; h = 1; }
    if (ep >= 0) {
        if (ep > 60 || bitlen128(num) + ep > 125 || bitlen128(h) + ep > 125) return -1;
        num <<= ep; h <<= ep;
        quo = num / den; rem = num % den;
    } else {
        if (-ep > 125 || bitlen128(den) - ep > 125) return -1;
        if (den == 1) {
            quo = num >> (-ep); rem = num & ((((u128)1) << (-ep)) - 1);
            den = ((u128)1) << (-ep);
        } else {
            den <<= -ep;
            quo = num / den; rem = num % den;
        }
    }
    if (quo >> 63) return -1;
    *F = (uint64_t)quo;
    twice = rem << 1;
    if (twice == den) return 1;
    down = twice < den;
    *D = (uint64_t)quo + (down ? 0u : 1u);
    /* distance to x, doubled, in units of 1/den: 2 rem (D below x) or 2 (den - rem) (above) */
    {
        u128 dist = down ? twice : ((den - rem) << 1);
        u128 lim = (down && asym) ? (h >> 1) : h;  /* below 2^k the gap to the neighbour is half */
        int even = !(m & 1u);
        *fits = even ? (dist <= lim) : (dist < lim);
    }
    return 0;
}

static inline char *put_uint(char *p, uint64_t v, int ndig)
{
    int i;
    for (i = ndig - 1; i >= 0; --i) { p[i] = (char)('0' + (int)(v % 10u)); v /= 10u; }
    return p + ndig;
}

/* repr(x) into p; returns the end, or NULL when left to Python */
static char *repr_double(double x, char *p)
{
    uint64_t bits, m, D = 0, F = 0;
    int be, e, p_dig, e10, e10_0, k, decpt, r, fits = 0, asym, i;
    char dig[20];
    if (!isfinite(x)) { memcpy(p, "null", 4); return p + 4; }
    memcpy(&bits, &x, 8);
    if (bits >> 63) *p++ = '-';
    be = (int)((bits >> 52) & 0x7ff);
    m = bits & ((((uint64_t)1) << 52) - 1);
    if (be == 0) {
        if (m == 0) { memcpy(p, "0.0", 3); return p + 3; }
        return NULL; /* subnormal */
    }
    m |= ((uint64_t)1) << 52;
    e = be - 1075;
    asym = (m == (((uint64_t)1) << 52));
    e10_0 = (int)floor(log10(fabs(x)));
    for (p_dig = 15; p_dig <= 17; ++p_dig) {
        int tries;
        e10 = e10_0;  /* a rounding up to the next decade at p digits says nothing about p + 1 */
        for (tries = 0; tries < 3; ++tries) {
            /* the decade from the floor of x 10^q (exact), then the rounding */
            r = round_scaled(m, e, p_dig - 1 - e10, asym, &D, &F, &fits);
            if (r != 0) return NULL;
            if (F >= pow10_tab[p_dig]) { e10 += 1; continue; }
            if (F < pow10_tab[p_dig - 1]) { e10 -= 1; continue; }
            break;
        }
        if (tries == 3) return NULL;
        if (D == pow10_tab[p_dig]) { D = pow10_tab[p_dig - 1]; e10 += 1; }  /* rounded up to 10^(e10+1) */
        if (fits) break;
        if (asym) return NULL;
    }
    if (p_dig > 17) return NULL;
    /* digits without trailing zeros */
    put_uint(dig, D, p_dig);
    k = p_dig;
    while (k > 1 && dig[k - 1] == '0') --k;
    decpt = e10 + 1;
    if (decpt <= -4 || decpt > 16) {
        int ex = decpt - 1;
        *p++ = dig[0];
        if (k > 1) { *p++ = '.'; memcpy(p, dig + 1, (size_t)(k - 1)); p += k - 1; }
        *p++ = 'e';
        *p++ = ex < 0 ? '-' : '+';
        if (ex < 0) ex = -ex;
        if (ex >= 100) p = put_uint(p, (uint64_t)ex, 3);
        else p = put_uint(p, (uint64_t)ex, 2);
    } else if (decpt <= 0) {
        *p++ = '0'; *p++ = '.';
        for (i = 0; i < -decpt; ++i) *p++ = '0';
        memcpy(p, dig, (size_t)k); p += k;
    } else if (decpt < k) {
        memcpy(p, dig, (size_t)decpt); p += decpt;
        *p++ = '.';
        memcpy(p, dig + decpt, (size_t)(k - decpt)); p += k - decpt;
    } else {
        memcpy(p, dig, (size_t)k); p += k;
        for (i = 0; i < decpt - k; ++i) *p++ = '0';
        *p++ = '.'; *p++ = '0';
    }
    return p;
}

/* Rows of a JSON array: n_rows rows of per_row doubles (row-major x), each
 * row written as piece[0] v0 piece[1] v1 ... piece[per_row], rows joined by
 * ", ".  The pieces are concatenated in `pieces`, piece j spanning
 * [off[j], off[j+1]).  Returns the bytes written, or -1 when `cap` would be
 * exceeded.  Values left to Python: byte 0x01 at their place, their index
 * in fail[] (*nfail of them). */
long rfob_format_doubles(const double *x, long n_rows, long per_row, const char *pieces,
                         const long *off, char *out, long cap, long *fail, long *nfail)
{
    long i, j, nf = 0;
    char *p = out, *end = out + cap;
    if (!fmt_ready) fmt_init();
    for (i = 0; i < n_rows; ++i) {
        if (end - p < 2 + per_row * 26 + (off[per_row + 1] - off[0])) return -1;
        if (i) { *p++ = ','; *p++ = ' '; }
        for (j = 0; j <= per_row; ++j) {
            long len = off[j + 1] - off[j];
            if (len) { memcpy(p, pieces + off[j], (size_t)len); p += len; }
            if (j < per_row) {
                char *q = repr_double(x[i * per_row + j], p);
                if (q == NULL) { *p++ = '\x01'; fail[nf++] = i * per_row + j; }
                else p = q;
            }
        }
    }
    *nfail = nf;
    return (long)(p - out);
}
#else
long rfob_format_doubles(const double *x, long n_rows, long per_row, const char *pieces,
                         const long *off, char *out, long cap, long *fail, long *nfail)
{
    (void)x; (void)n_rows; (void)per_row; (void)pieces; (void)off; (void)out; (void)cap; (void)fail;
    *nfail = 0;
    return -2; /* no 128-bit integers: the caller formats in Python */
}
#endif

#ifdef _WIN32
/* setuptools links extension modules with /EXPORT:PyInit__simkernel; the
 * library is loaded with ctypes, never imported. */
__declspec(dllexport) void *PyInit__simkernel(void) { return NULL; }
#endif
