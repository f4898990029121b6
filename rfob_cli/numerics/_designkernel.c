/*
 * Design evaluation kernel: the two batched figures the objective's search
 * (rfob_cli/synthesis/objective.py) computes for every candidate design.
 *
 *   rfob_least_damping_gv  the damping ratio of the least-damped complex
 *                          pole pair of the designed loop *with the velocity
 *                          filter* (the block equations of
 *                          rfob_cli.loop.blockdiagram._rows, eigenvalues by
 *                          balancing, Hessenberg reduction and the Francis
 *                          double-shift QR iteration);
 *   rfob_settling_times    the 2 % settling time of
 *                          H(s) = prod(-p) (1 + z s)(1 + w s) / prod(s - p) from its
 *                          partial fractions (the algorithm of
 *                          objective.settling_times, step by step).
 *
 * Plain C, no Python C-API, loaded with ctypes by rfob_cli/numerics/native.py.
 * Each function has a numpy twin (blockdiagram.designed_loop_poles with
 * objective.least_damping; objective.settling_times); the tests compare them
 * (settling times to 1e-11 relative; damping to 1e-11, or within the
 * eigenvalue condition bound where a slow pair sits beside fast poles; where
 * the poles of eq. (28) nearly coincide, xi -> 1, the residues cancel and
 * both routes are good to about 1e-10 only).  Without a compiler the package installs without this
 * object and the numpy twins run instead.
 */

#include <math.h>

#define RFOB_DESIGN_KERNEL_VERSION 2  /* 2: the second zero w (the force, F = (1 + s/g) F_hat) */
#define NMAX 8

int rfob_design_kernel_version(void) { return RFOB_DESIGN_KERNEL_VERSION; }

#define A(i, j) a[(i) * n + (j)]

/* Diagonal similarity by powers of 2 so that rows and columns have
 * comparable norms (the balancing of EISPACK balanc / LAPACK dgebal without
 * the permutations): the eigenvalues of widely scaled loops keep their
 * relative accuracy. */
static void balance(double *a, int n)
{
    int done = 0;
    while (!done) {
        done = 1;
        for (int i = 0; i < n; i++) {
            double c = 0.0, r = 0.0;
            for (int j = 0; j < n; j++) {
                if (j != i) {
                    c += fabs(A(j, i));
                    r += fabs(A(i, j));
                }
            }
            if (c == 0.0 || r == 0.0)
                continue;
            double g = r / 2.0, f = 1.0, s = c + r;
            while (c < g) {
                f *= 2.0;
                c *= 4.0;
            }
            g = r * 2.0;
            while (c > g) {
                f /= 2.0;
                c /= 4.0;
            }
            if ((c + r) / f < 0.95 * s) {
                done = 0;
                g = 1.0 / f;
                for (int j = 0; j < n; j++)
                    A(i, j) *= g;
                for (int j = 0; j < n; j++)
                    A(j, i) *= f;
            }
        }
    }
}

/* Reduction to upper Hessenberg form by stabilised elementary similarity
 * transformations (Gaussian elimination with partial pivoting); the entries
 * below the subdiagonal are set to zero. */
static void hessenberg(double *a, int n)
{
    for (int m = 1; m < n - 1; m++) {
        double x = 0.0;
        int piv = m;
        for (int j = m; j < n; j++) {
            if (fabs(A(j, m - 1)) > fabs(x)) {
                x = A(j, m - 1);
                piv = j;
            }
        }
        if (piv != m) {
            for (int j = m - 1; j < n; j++) {
                double t = A(piv, j);
                A(piv, j) = A(m, j);
                A(m, j) = t;
            }
            for (int j = 0; j < n; j++) {
                double t = A(j, piv);
                A(j, piv) = A(j, m);
                A(j, m) = t;
            }
        }
        if (x != 0.0) {
            for (int i = m + 1; i < n; i++) {
                double y = A(i, m - 1);
                if (y != 0.0) {
                    y /= x;
                    A(i, m - 1) = 0.0;
                    for (int j = m; j < n; j++)
                        A(i, j) -= y * A(m, j);
                    for (int j = 0; j < n; j++)
                        A(j, m) += y * A(j, i);
                }
            }
        }
    }
}

static inline double sign_of(double a, double b) { return b >= 0.0 ? fabs(a) : -fabs(a); }

/* Eigenvalues of an upper Hessenberg matrix (destroyed): the Francis
 * double-shift QR iteration with deflation on negligible subdiagonal
 * entries and exceptional shifts after 10 and 20 iterations (as EISPACK
 * hqr).  Returns 0, or -1 when an eigenvalue needs more than 30 n
 * iterations. */
static int hqr(double *a, int n, double *wr, double *wi)
{
    double anorm = 0.0, t = 0.0;
    double p = 0.0, q = 0.0, r = 0.0, s, w, x, y, z = 0.0;
    for (int i = 0; i < n; i++)
        for (int j = i > 0 ? i - 1 : 0; j < n; j++)
            anorm += fabs(A(i, j));
    int nn = n - 1;
    while (nn >= 0) {
        int its = 0, l;
        do {
            for (l = nn; l >= 1; l--) {
                s = fabs(A(l - 1, l - 1)) + fabs(A(l, l));
                if (s == 0.0)
                    s = anorm;
                if (fabs(A(l, l - 1)) + s == s) {
                    A(l, l - 1) = 0.0;
                    break;
                }
            }
            x = A(nn, nn);
            if (l == nn) {  /* one root found */
                wr[nn] = x + t;
                wi[nn] = 0.0;
                nn--;
            } else {
                y = A(nn - 1, nn - 1);
                w = A(nn, nn - 1) * A(nn - 1, nn);
                if (l == nn - 1) {  /* two roots found */
                    p = 0.5 * (y - x);
                    q = p * p + w;
                    z = sqrt(fabs(q));
                    x += t;
                    if (q >= 0.0) {
                        z = p + sign_of(z, p);
                        wr[nn - 1] = wr[nn] = x + z;
                        if (z != 0.0)
                            wr[nn] = x - w / z;
                        wi[nn - 1] = wi[nn] = 0.0;
                    } else {
                        wr[nn - 1] = wr[nn] = x + p;
                        wi[nn - 1] = -z;
                        wi[nn] = z;
                    }
                    nn -= 2;
                } else {
                    if (its == 30 * n)
                        return -1;
                    if (its == 10 || its == 20) {  /* exceptional shift */
                        t += x;
                        for (int i = 0; i <= nn; i++)
                            A(i, i) -= x;
                        s = fabs(A(nn, nn - 1)) + fabs(A(nn - 1, nn - 2));
                        y = x = 0.75 * s;
                        w = -0.4375 * s * s;
                    }
                    ++its;
                    int m;
                    for (m = nn - 2; m >= l; m--) {  /* two consecutive small subdiagonals */
                        z = A(m, m);
                        r = x - z;
                        s = y - z;
                        p = (r * s - w) / A(m + 1, m) + A(m, m + 1);
                        q = A(m + 1, m + 1) - z - r - s;
                        r = A(m + 2, m + 1);
                        s = fabs(p) + fabs(q) + fabs(r);
                        p /= s;
                        q /= s;
                        r /= s;
                        if (m == l)
                            break;
                        double u = fabs(A(m, m - 1)) * (fabs(q) + fabs(r));
                        double v = fabs(p) * (fabs(A(m - 1, m - 1)) + fabs(z) + fabs(A(m + 1, m + 1)));
                        if (u + v == v)
                            break;
                    }
                    for (int i = m + 2; i <= nn; i++) {
                        A(i, i - 2) = 0.0;
                        if (i != m + 2)
                            A(i, i - 3) = 0.0;
                    }
                    for (int k = m; k <= nn - 1; k++) {  /* the double QR step on rows l..nn, columns m..nn */
                        if (k != m) {
                            p = A(k, k - 1);
                            q = A(k + 1, k - 1);
                            r = 0.0;
                            if (k != nn - 1)
                                r = A(k + 2, k - 1);
                            if ((x = fabs(p) + fabs(q) + fabs(r)) != 0.0) {
                                p /= x;
                                q /= x;
                                r /= x;
                            }
                        }
                        if ((s = sign_of(sqrt(p * p + q * q + r * r), p)) != 0.0) {
                            if (k == m) {
                                if (l != m)
                                    A(k, k - 1) = -A(k, k - 1);
                            } else {
                                A(k, k - 1) = -s * x;
                            }
                            p += s;
                            x = p / s;
                            y = q / s;
                            z = r / s;
                            q /= p;
                            r /= p;
                            for (int j = k; j <= nn; j++) {
                                p = A(k, j) + q * A(k + 1, j);
                                if (k != nn - 1) {
                                    p += r * A(k + 2, j);
                                    A(k + 2, j) -= p * z;
                                }
                                A(k + 1, j) -= p * y;
                                A(k, j) -= p * x;
                            }
                            int mmin = nn < k + 3 ? nn : k + 3;
                            for (int i = l; i <= mmin; i++) {
                                p = x * A(i, k) + y * A(i, k + 1);
                                if (k != nn - 1) {
                                    p += z * A(i, k + 2);
                                    A(i, k + 2) -= p * r;
                                }
                                A(i, k + 1) -= p * q;
                                A(i, k) -= p;
                            }
                        }
                    }
                }
            }
        } while (l < nn - 1);
    }
    return 0;
}

/* Eigenvalues of a general real n x n matrix (row-major, destroyed). */
int rfob_eigenvalues(double *a, int n, double *wr, double *wi)
{
    if (n < 1 || n > NMAX)
        return -1;
    for (int i = 0; i < n * n; i++)  /* balancing would not terminate on inf */
        if (!isfinite(a[i]))
            return -1;
    balance(a, n);
    hessenberg(a, n);
    return hqr(a, n, wr, wi);
}

#undef A

/* objective.least_damping of one set of poles. */
static double least_damping(const double *wr, const double *wi, int n)
{
    double pair = 1.0;
    int unstable = 0;
    for (int i = 0; i < n; i++) {
        double mag = hypot(wr[i], wi[i]);
        double lim = 1e-9 * (mag > 1e-300 ? mag : 1e-300);
        if (fabs(wi[i]) > lim) {
            double zeta = -wr[i] / mag;
            if (zeta < pair || zeta != zeta)
                pair = zeta;
        }
        if (wr[i] >= 0.0)
            unstable = 1;
    }
    if (unstable && pair > -1.0)  /* np.minimum(pair, -1): NaN stays NaN */
        pair = -1.0;
    return pair;
}

/*
 * Least damping with the velocity filter of a batch of designed loops
 * (blockdiagram.designed_loop_poles then objective.least_damping): K_Fn =
 * K_F, M_mn = alpha M, perfect identification, g_DOB = g_RFOB = g.  States
 * x (when keep_x), v, v_m, q_dob, q_rfob.  d and k are read with strides
 * d_step, k_step (0: one value for the whole batch).  zeta[i] is NaN where
 * the eigenvalues did not converge (the caller computes those rows by the
 * numpy route).  Returns the number of such rows.
 */
long rfob_least_damping_gv(long n, double mass, double thrust, double gv, double alpha,
                           const double *g, const double *c_f, const double *d, long d_step,
                           const double *k, long k_step, int keep_x, double *zeta)
{
    const double mn = alpha * mass, kfn = thrust, mh = mass, kfh = thrust;
    long failed = 0;
    for (long c = 0; c < n; c++) {
        const double gc = g[c], cf = c_f[c], dc = d[c * d_step], kc = k[c * k_step];
        double a[25];
        const int ns = keep_x ? 5 : 4;
        const int o = keep_x ? 1 : 0;  /* index of v */
        const int iv = o, ivm = o + 1, iqd = o + 2, iqr = o + 3;
        for (int i = 0; i < ns * ns; i++)
            a[i] = 0.0;
        /* current = (M_mn a_des + F_dis_hat) / K_Fn over the states (the rows of _rows) */
        const double cur_vm = (mn * (cf * (gc * mh)) + -(gc * mn)) / kfn;
        const double cur_qd = 1.0 / kfn;
        const double cur_qr = (mn * (cf * -1.0)) / kfn;
#define S(i, j) a[(i) * ns + (j)]
        if (keep_x) {
            S(0, iv) = 1.0;          /* x' = v */
            S(iv, 0) = -kc / mass;   /* v' = (K_F I - D v - K x) / M */
        }
        S(iv, iv) = -dc / mass;
        S(iv, ivm) = thrust * cur_vm / mass;
        S(iv, iqd) = thrust * cur_qd / mass;
        S(iv, iqr) = thrust * cur_qr / mass;
        S(ivm, iv) = gv;             /* v_m' = g_v (v - v_m) */
        S(ivm, ivm) = -gv;
        S(iqd, ivm) = gc * (kfn * cur_vm + gc * mn);  /* q_dob' = g (K_Fn I + g M_mn v_m - q_dob) */
        S(iqd, iqd) = gc * (kfn * cur_qd - 1.0);
        S(iqd, iqr) = gc * (kfn * cur_qr);
        S(iqr, ivm) = gc * (kfh * cur_vm + gc * mh);  /* q_rfob' = g (K_F_hat I + g M_hat v_m - q_rfob) */
        S(iqr, iqd) = gc * (kfh * cur_qd);
        S(iqr, iqr) = gc * (kfh * cur_qr - 1.0);
#undef S
        double wr[5], wi[5];
        int ok = 1;
        for (int i = 0; i < ns * ns; i++)
            if (!isfinite(a[i]))
                ok = 0;
        if (ok && rfob_eigenvalues(a, ns, wr, wi) == 0) {
            zeta[c] = least_damping(wr, wi, ns);
        } else {
            zeta[c] = NAN;
            failed++;
        }
    }
    return failed;
}

/* exp(x), without calling exp where it underflows to +0 (x < -746: exp is below half the least
 * subnormal there, so this is the same value): glibc's exp takes a slow path (errno, the underflow
 * flag) for such arguments, and the fast modes of a long, slow scan hit it at every sample */
static inline double exp_or_zero(double x) { return x < -746.0 ? 0.0 : exp(x); }

/*
 * 2 % settling time of H(s) = prod(-p) (1 + z s)(1 + w s) / prod(s - p) for
 * a batch (objective.settling_times, step by step): np poles a row (re, im
 * arrays, row-major n x np), distinct, in the open left half plane; ww NULL
 * for w = 0.  out[i] = inf where the response could not be resolved.
 */
void rfob_settling_times(long n, int np_, const double *pre, const double *pim, const double *zz,
                         const double *ww, double band, double *out)
{
    const double pi = 3.14159265358979323846;
    if (np_ < 1 || np_ > NMAX) {
        for (long c = 0; c < n; c++)
            out[c] = INFINITY;
        return;
    }
    for (long c = 0; c < n; c++) {
        const double *re = pre + c * np_, *im = pim + c * np_;
        double rr[NMAX], ri[NMAX], mag[NMAX];
        double gr = 1.0, gi = 0.0;  /* gain = prod(-p) */
        for (int i = 0; i < np_; i++) {
            double ar = -re[i], ai = -im[i];
            double t = gr * ar - gi * ai;
            gi = gr * ai + gi * ar;
            gr = t;
        }
        double magsum = 0.0, minneg = INFINITY, wmax = 0.0;
        int bad = 0;
        for (int i = 0; i < np_; i++) {
            /* prod over j of (p_i - p_j), the diagonal factor 1 */
            double dr = 1.0, di = 0.0;
            for (int j = 0; j < np_; j++) {
                double er = j == i ? 1.0 : re[i] - re[j], ei = j == i ? 0.0 : im[i] - im[j];
                double t = dr * er - di * ei;
                di = dr * ei + di * er;
                dr = t;
            }
            /* den = p_i * prod */
            double denr = re[i] * dr - im[i] * di, deni = re[i] * di + im[i] * dr;
            /* num = gain * (1 + z p_i) (1 + w p_i) */
            double fr = 1.0 + zz[c] * re[i], fi = zz[c] * im[i];
            if (ww) {
                double hr = 1.0 + ww[c] * re[i], hi_ = ww[c] * im[i];
                double t = fr * hr - fi * hi_;
                fi = fr * hi_ + fi * hr;
                fr = t;
            }
            double numr = gr * fr - gi * fi, numi = gr * fi + gi * fr;
            double dd = denr * denr + deni * deni;
            rr[i] = (numr * denr + numi * deni) / dd;
            ri[i] = (numi * denr - numr * deni) / dd;
            mag[i] = hypot(rr[i], ri[i]);
            magsum += mag[i];
            if (-re[i] < minneg)
                minneg = -re[i];
            if (fabs(im[i]) > wmax)
                wmax = fabs(im[i]);
            if (!isfinite(rr[i]) || !isfinite(ri[i]))
                bad = 1;
        }
        out[c] = INFINITY;
        if (bad)
            continue;
        /* time after which the envelope sum |r_i| exp(sigma_i t) <= band: 12 bisections */
        double hi = log((magsum > band ? magsum : band) / band) / minneg, lo = 0.0;
        for (int it = 0; it < 12; it++) {
            double mid = 0.5 * (lo + hi), env = 0.0;
            for (int i = 0; i < np_; i++)
                env += mag[i] * exp_or_zero(re[i] * mid);
            if (env > band)
                lo = mid;
            else
                hi = mid;
        }
        const double t_up = hi;
        double dt = t_up / 256.0;
        if (wmax > 0.0 && pi / (48.0 * wmax) < dt)
            dt = pi / (48.0 * wmax);
        if (!(isfinite(t_up) && t_up > 0.0 && isfinite(dt) && dt > 0.0))
            continue;
#define ERR(T, OUT) do {                                                        \
            double s_ = 0.0;                                                    \
            for (int i_ = 0; i_ < np_; i_++) {                                  \
                double e_ = exp_or_zero(re[i_] * (T)), cr_ = cos(im[i_] * (T)), si_ = sin(im[i_] * (T)); \
                s_ += rr[i_] * (e_ * cr_) - ri[i_] * (e_ * si_);                \
            }                                                                   \
            (OUT) = fabs(s_);                                                   \
        } while (0)
        /* backward scan from t_up in steps of dt, 32 a block, for the last excursion; within a
         * block exp(p t) is stepped by exp(-p dt) (a complex product, not exp/cos/sin a sample:
         * the drift over 32 steps is ~1e-15 relative), restarted exactly at each block.  A mode
         * that would grow by more than e^50 over a block is evaluated directly instead (its
         * step would overflow, or multiply a start value that underflowed) */
        double br[NMAX], bi[NMAX];  /* exp(-p dt) */
        int direct[NMAX];  /* a mode that grows more than e^50 over a block backwards: exp() each sample */
        for (int i = 0; i < np_; i++) {
            direct[i] = -re[i] * dt * 32.0 >= 50.0;
            double e = direct[i] ? 0.0 : exp(-re[i] * dt);
            br[i] = e * cos(-im[i] * dt);
            bi[i] = e * sin(-im[i] * dt);
        }
        double start = t_up, t_out = NAN;
        for (int blk = 0; blk < 100; blk++) {
            double er[NMAX], ei[NMAX];
            for (int i = 0; i < np_; i++) {
                double e = exp_or_zero(re[i] * start);
                er[i] = e == 0.0 ? 0.0 : e * cos(im[i] * start);  /* +-0 either way: the same sums */
                ei[i] = e == 0.0 ? 0.0 : e * sin(im[i] * start);
            }
            double t = start;
            for (int s = 1; s <= 32; s++) {
                t = start - dt * (double)s;
                double e;
                if (t <= 0.0) {  /* clipped at t = 0, as np.maximum(..., 0) */
                    t = 0.0;
                    ERR(t, e);
                } else {
                    double acc = 0.0;
                    for (int i = 0; i < np_; i++) {
                        if (direct[i]) {
                            double x = exp_or_zero(re[i] * t);
                            er[i] = x == 0.0 ? 0.0 : x * cos(im[i] * t);
                            ei[i] = x == 0.0 ? 0.0 : x * sin(im[i] * t);
                        } else {
                            double xr = er[i] * br[i] - ei[i] * bi[i];
                            ei[i] = er[i] * bi[i] + ei[i] * br[i];
                            er[i] = xr;
                        }
                        acc += rr[i] * er[i] - ri[i] * ei[i];
                    }
                    e = fabs(acc);
                }
                if (e > band) {
                    t_out = t;
                    break;
                }
            }
            if (!isnan(t_out))
                break;
            start = t;
            if (!(t > 0.0))
                break;
        }
        if (isnan(t_out))
            continue;
        /* the end of the last excursion: 33 points in [t_out, t_out + dt] */
        double tt[33], ee[33];
        int last = -1;
        {
            double er[NMAX], ei[NMAX], fr_[NMAX], fi_[NMAX];  /* exp(p t), exp(p dt / 32) */
            for (int i = 0; i < np_; i++) {
                double e = exp_or_zero(re[i] * t_out), f = exp_or_zero(re[i] * dt / 32.0);
                er[i] = e * cos(im[i] * t_out);
                ei[i] = e * sin(im[i] * t_out);
                fr_[i] = f * cos(im[i] * dt / 32.0);
                fi_[i] = f * sin(im[i] * dt / 32.0);
            }
            for (int s = 0; s <= 32; s++) {
                tt[s] = t_out + dt * ((double)s / 32.0);
                double acc = 0.0;
                for (int i = 0; i < np_; i++) {
                    if (s > 0) {
                        double xr = er[i] * fr_[i] - ei[i] * fi_[i];
                        ei[i] = er[i] * fi_[i] + ei[i] * fr_[i];
                        er[i] = xr;
                    }
                    acc += rr[i] * er[i] - ri[i] * ei[i];
                }
                ee[s] = fabs(acc) - band;
                if (ee[s] > 0.0)
                    last = s;
            }
        }
#undef ERR
        /* the first sample after the last one outside, and that one: the crossing between them
         * (none outside: the scan's sample at t_out was within rounding of the band, so t_out) */
        if (last < 0) {
            out[c] = t_out;
            continue;
        }
        int i1 = last + 1 > 32 ? 32 : last + 1;
        int i0 = i1 - 1;
        double e0 = ee[i0], e1 = ee[i1];
        double wgt = e0 != e1 ? e0 / (e0 - e1) : 1.0;
        if (wgt < 0.0)
            wgt = 0.0;
        if (wgt > 1.0)
            wgt = 1.0;
        out[c] = tt[i0] + wgt * (tt[i1] - tt[i0]);
    }
}
