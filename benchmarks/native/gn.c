/* The C twin of synth/solvers/_kernels.py's Gauss-Newton loop, line for line (benchmark only).
 *
 * Every function below is the numba function of the same name without the leading "nk_"/"s_":
 * the same sums in the same order, the same BLAS/LAPACK calls (dsyrk for JᵀJ, dgemv, ddot, dgesv)
 * through the same addresses (numpy's OpenBLAS), the same stopping rules and stop codes, and
 * float ** int as numba computes it (exponentiation by squaring). Build without -ffast-math and
 * with -ffp-contract=off (numba contracts no a*b+c into an FMA either), or the iterates drift. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "gn.h"

enum { MAX_ITER, SOLVED, STATIONARY, SMALL_STEP, DIVERGED_START, SINGULAR, DIVERGED_R, LS_FAILED };

/* _work: every array the iteration writes, allocated once per solve */
typedef struct {
    double *z, *y, *v, *d, *Q, *gk, *pre, *Jf, *A, *g, *dx, *Jd, *XT, *RT, *FT, *C, *dy, *p, *q, *y2, *s;
    int64_t *ipiv;
    int64_t nx, m, n;
    const nk_blas *B;
} work;

static const int64_t ONE = 1;
static const double ALPHA = 1.0, BETA = 0.0;

static double dot(const work *W, const double *a, const double *b, int64_t len)
{
    return W->B->ddot(&len, a, &ONE, b, &ONE);
}

/* float ** int64 as numba's int_power_impl */
static double ipow(double a, int64_t b)
{
    double r = 1.0;
    int invert = b < 0;
    int64_t e = invert ? -b : b;
    if (e > 0x10000)
        return pow(a, (double)b);
    while (e != 0) {
        if (e & 1)
            r *= a;
        e >>= 1;
        a *= a;
    }
    return invert ? 1.0 / r : r;
}

static void factors_into(const double *z, const nk_kernel *K, double *y, double *v, double *d, int with_d)
{
    int64_t n = K->nf;
    memset(y, 0, (size_t)n * sizeof(double));
    for (int64_t i = 0; i < K->nnz; i++)
        y[K->fid[i]] += z[K->fcols[i]] * K->fvals[i];
    for (int64_t i = 0; i < n; i++) {
        y[i] += K->fconst[i];
        v[i] = y[i];
    }
    for (int64_t j = 0; j < K->nsp; j++) {
        double s = y[K->sp_src[j]];
        int64_t c = K->sp_func[j];
        if (c == 1) {
            v[n + j] = 1.0 / s;
            if (with_d)
                d[n + j] = -v[n + j] * v[n + j];
        } else if (c == 2) {
            v[n + j] = cos(s);
            if (with_d)
                d[n + j] = -sin(s);
        } else {
            v[n + j] = sin(s);
            if (with_d)
                d[n + j] = cos(s);
        }
    }
}

static void terms_into(const nk_kernel *K, const double *v, double *out)
{
    const int64_t D = K->D, T = K->T;
    memset(out, 0, (size_t)K->m * sizeof(double));
    for (int64_t i = 0; i < T; i++) {
        double t = K->coef[i] * v[K->F[i]];
        for (int64_t k = 1; k < D; k++)
            t *= v[K->F[k * T + i]];
        out[K->trow[i]] += t;
    }
}

static void residual_at(const double *x, work *W, const nk_kernel *K, double *out)
{
    memcpy(W->z, x, (size_t)W->nx * sizeof(double));
    factors_into(W->z, K, W->y, W->v, W->d, 0);
    terms_into(K, W->v, out);
}

static void products_into(const nk_kernel *K, const double *v, double *Q, double *g, double *pre)
{
    const int64_t D = K->D, T = K->T;
    for (int64_t i = 0; i < T; i++) {
        double c = K->coef[i];
        for (int64_t k = 0; k < D; k++)
            g[k] = v[K->F[k * T + i]];
        if (D == 1) {
            Q[i] = c;
            continue;
        }
        pre[0] = c * g[0];
        for (int64_t k = 1; k < D - 1; k++)
            pre[k] = pre[k - 1] * g[k];
        Q[(D - 1) * T + i] = pre[D - 2];
        double suf = g[D - 1];
        for (int64_t k = D - 2; k > 0; k--) {
            Q[k * T + i] = pre[k - 1] * suf;
            suf = suf * g[k];
        }
        Q[i] = c * suf;
    }
}

static void jacobian_into(const nk_kernel *K, const double *v, const double *d, double *Q, double *g, double *pre,
                          double *Jf, int64_t size)
{
    products_into(K, v, Q, g, pre);
    memset(Jf, 0, (size_t)size * sizeof(double));
    for (int64_t e = 0; e < K->ne; e++) {
        double val = Q[K->e_q[e]] * K->e_u[e];
        if (!K->polynomial)
            val *= d[K->e_fac[e]];
        Jf[K->e_dense[e]] += val;
    }
}

static void coefficients(const double *z, const double *dx, const nk_kernel *K, work *W)
{
    const int64_t D = K->D, T = K->T, m = K->m;
    double *y = W->y2, *dy = W->dy, *C = W->C, *p = W->p, *q = W->q;
    memset(y, 0, (size_t)K->nf * sizeof(double));
    for (int64_t i = 0; i < K->nnz; i++)
        y[K->fid[i]] += z[K->fcols[i]] * K->fvals[i];
    for (int64_t i = 0; i < K->nf; i++)
        y[i] += K->fconst[i];
    memset(dy, 0, (size_t)K->nf * sizeof(double));
    for (int64_t i = 0; i < K->nm; i++)
        dy[K->mfid[i]] += dx[K->mcols[i]] * K->mvals[i];
    memset(C, 0, (size_t)((D + 1) * m) * sizeof(double));
    for (int64_t i = 0; i < T; i++) {
        p[0] = K->coef[i];
        int64_t n = 1;
        for (int64_t k = 0; k < D; k++) {
            double gk = y[K->F[k * T + i]], hk = dy[K->F[k * T + i]];
            q[0] = p[0] * gk;
            for (int64_t j = 1; j < n; j++)
                q[j] = p[j] * gk + p[j - 1] * hk;
            q[n] = p[n - 1] * hk;
            n += 1;
            memcpy(p, q, (size_t)n * sizeof(double));
        }
        for (int64_t j = 0; j < D + 1; j++)
            C[j * m + K->trow[i]] += p[j];
    }
}

/* step: the dense Gauss-Newton step into W->dx; returns LAPACK's info, *pred the predicted decrease */
static int64_t step(const double *x, const double *r, work *W, const nk_kernel *K, double floor_, double *pred)
{
    const int64_t nx = W->nx, m = W->m;
    const nk_blas *B = W->B;
    double *A = W->A;
    int64_t info = 0;
    memcpy(W->z, x, (size_t)nx * sizeof(double));
    factors_into(W->z, K, W->y, W->v, W->d, !K->polynomial);
    jacobian_into(K, W->v, W->d, W->Q, W->gk, W->pre, W->Jf, m * nx);
    B->dsyrk("L", "N", &nx, &m, &ALPHA, W->Jf, &nx, &BETA, A, &nx);
    double top = A[0];
    for (int64_t i = 0; i < nx; i++) {
        for (int64_t k = i + 1; k < nx; k++)
            A[k * nx + i] = A[i * nx + k];
        if (i && (A[i * nx + i] > top || isnan(A[i * nx + i])))
            top = A[i * nx + i];
    }
    B->dgemv("N", &nx, &m, &ALPHA, W->Jf, &nx, r, &ONE, &BETA, W->g, &ONE);
    double scale = top > 0 ? top : 1.0;
    for (int64_t i = 0; i < nx; i++) {
        A[i * nx + i] += floor_ * scale;
        W->dx[i] = -W->g[i];
    }
    B->dgesv(&nx, &ONE, A, &nx, W->ipiv, W->dx, &nx, &info);
    B->dgemv("T", &nx, &m, &ALPHA, W->Jf, &nx, W->dx, &ONE, &BETA, W->Jd, &ONE);
    *pred = -(2.0 * dot(W, W->g, W->dx, nx) + dot(W, W->Jd, W->Jd, m));
    return info;
}

static int64_t trials(const double *x, const double *dx, double span, work *W, const nk_kernel *K,
                      const double *lower, const double *upper, const double *ts, int use_along, int bounded)
{
    const int64_t nx = W->nx, n = W->n, m = W->m, D1 = K->D + 1;
    int64_t k = -1;
    for (int64_t t = 0; t < n; t++) {
        double tt = ts[t] * span;
        double *xt = W->XT + t * nx, *rt = W->RT + t * m;
        for (int64_t i = 0; i < nx; i++)
            xt[i] = x[i] + tt * dx[i];
        if (use_along) {
            memset(rt, 0, (size_t)m * sizeof(double));
            for (int64_t j = 0; j < D1; j++) {
                double w = ipow(tt, j);
                for (int64_t i = 0; i < m; i++)
                    rt[i] += w * W->C[j * m + i];
            }
        } else {
            if (bounded)
                for (int64_t i = 0; i < nx; i++) {
                    if (xt[i] < lower[i])
                        xt[i] = lower[i];
                    if (xt[i] > upper[i])
                        xt[i] = upper[i];
                }
            residual_at(xt, W, K, rt);
        }
        double ft = dot(W, rt, rt, m);
        W->FT[t] = isfinite(ft) ? ft : INFINITY;
        if (k < 0 || W->FT[t] < W->FT[k])
            k = t;
    }
    return k;
}

/* _search: Fig. 7's line search into xn, rn; returns found, *f the new cost */
static int search(const double *x, double *f, const double *dx, work *W, const nk_kernel *K, const double *lower,
                  const double *upper, const double *ts, int use_along, int bounded, double *xn, double *rn)
{
    const int64_t nx = W->nx, m = W->m;
    if (use_along) {
        memcpy(W->z, x, (size_t)nx * sizeof(double));
        coefficients(W->z, dx, K, W);
    }
    double span = 1.0;
    for (int rep = 0; rep < 4; rep++) {
        int64_t k = trials(x, dx, span, W, K, lower, upper, ts, use_along, bounded);
        if (W->FT[k] < *f) {
            memcpy(xn, W->XT + k * nx, (size_t)nx * sizeof(double));
            if (!use_along) {
                memcpy(rn, W->RT + k * m, (size_t)m * sizeof(double));
                *f = W->FT[k];
                return 1;
            }
            residual_at(xn, W, K, rn);
            *f = dot(W, rn, rn, m);
            return 1;
        }
        span /= (double)W->n;
    }
    return 0;
}

static void release(work *W, double **own, int count)
{
    for (int i = 0; i < count; i++)
        free(own[i]);
    free(W->ipiv);
}

int nk_gn_loop(const nk_blas *B, const nk_kernel *K, const double *x0, int64_t nx, const double *consts,
               int64_t nc, const double *lower, const double *upper, const double *ts, int64_t n, int use_along,
               double tol, int64_t max_iter, double ftol, double xtol, double cap, double floor_,
               double *x_out, double *r_out, double *X, double *Fs, nk_result *res)
{
    const int64_t m = K->m, nf = K->nf, nv = K->nf + K->nsp, D = K->D, T = K->T;
    work W = {0};
    W.nx = nx, W.m = m, W.n = n, W.B = B;
    double **slots[] = {&W.z, &W.y, &W.v, &W.d, &W.Q, &W.gk, &W.pre, &W.Jf, &W.A, &W.g, &W.dx, &W.Jd,
                        &W.XT, &W.RT, &W.FT, &W.C, &W.dy, &W.p, &W.q, &W.y2, &W.s};
    int64_t sizes[] = {nx + nc, nf, nv, nv, D * T, D, D, m * nx, nx * nx, nx, nx, m,
                       n * nx, n * m, n, (D + 1) * m, nf, D + 1, D + 1, nf, nx};
    enum { NW = sizeof(sizes) / sizeof(sizes[0]) };
    double *own[NW + 4];
    double *bufs[4];  /* x, xn, r, rn */
    int64_t bsz[4] = {nx, nx, m, m};
    for (int i = 0; i < NW; i++) {
        own[i] = *slots[i] = malloc((size_t)(sizes[i] > 0 ? sizes[i] : 1) * sizeof(double));
        if (!own[i]) {
            release(&W, own, i);
            return -1;
        }
    }
    for (int i = 0; i < 4; i++) {
        own[NW + i] = bufs[i] = malloc((size_t)(bsz[i] > 0 ? bsz[i] : 1) * sizeof(double));
        if (!bufs[i]) {
            release(&W, own, NW + i);
            return -1;
        }
    }
    W.ipiv = calloc((size_t)(nx > 0 ? nx : 1), sizeof(int64_t));
    if (!W.ipiv) {
        release(&W, own, NW + 4);
        return -1;
    }
    for (int64_t i = 0; i < nv; i++)
        W.d[i] = 1.0;  /* np.ones(nv) */
    memcpy(W.z + nx, consts, (size_t)nc * sizeof(double));
    int bounded = 0;
    for (int64_t i = 0; i < nx; i++)
        bounded = bounded || isfinite(lower[i]) || isfinite(upper[i]);
    use_along = use_along && !bounded;
    double *x = bufs[0], *xn = bufs[1], *r = bufs[2], *rn = bufs[3], *dx = W.dx;
    memcpy(x, x0, (size_t)nx * sizeof(double));
    residual_at(x, &W, K, r);
    double f = dot(&W, r, r, m);
    memcpy(X, x, (size_t)nx * sizeof(double));
    Fs[0] = f;
    int64_t nt = 1, it_out = 0, code = MAX_ITER;
    double val = 0.0;
    if (!isfinite(f)) {
        code = DIVERGED_START;
        goto done;
    }
    for (int64_t it = 1; it < max_iter + 2; it++) {
        if (f <= tol) {
            it_out = it - 1, code = SOLVED;
            goto done;
        }
        if (it > max_iter)
            break;
        double pred;
        int64_t info = step(x, r, &W, K, floor_, &pred);
        int finite = 1;
        for (int64_t i = 0; i < nx; i++)
            finite = finite && isfinite(dx[i]);
        if (info != 0 || !finite) {
            it_out = it, code = SINGULAR;
            goto done;
        }
        if (ftol >= 0 && pred <= ftol * f) {
            it_out = it - 1, code = STATIONARY, val = f != 0.0 ? pred / f : 0.0;
            goto done;
        }
        if (cap < INFINITY) {
            double nrm = sqrt(dot(&W, dx, dx, nx));
            if (nrm > cap) {
                double c = cap / nrm;
                for (int64_t i = 0; i < nx; i++)
                    dx[i] *= c;
            }
        }
        double fn = f;
        if (!search(x, &fn, dx, &W, K, lower, upper, ts, use_along, bounded, xn, rn)) {
            it_out = it, code = LS_FAILED;
            goto done;
        }
        double *sw = x;  /* xn now holds the previous iterate */
        x = xn, xn = sw, sw = r, r = rn, rn = sw, f = fn;
        memcpy(X + nt * nx, x, (size_t)nx * sizeof(double));
        Fs[nt] = f;
        nt += 1;
        if (!isfinite(f)) {
            it_out = it, code = DIVERGED_R;
            goto done;
        }
        if (xtol >= 0) {
            for (int64_t i = 0; i < nx; i++)
                W.s[i] = x[i] - xn[i];
            double size = sqrt(dot(&W, W.s, W.s, nx));
            if (size <= xtol * (xtol + sqrt(dot(&W, x, x, nx)))) {
                it_out = it, code = SMALL_STEP, val = size;
                goto done;
            }
        }
    }
    it_out = max_iter, code = MAX_ITER;
done:
    memcpy(x_out, x, (size_t)nx * sizeof(double));
    memcpy(r_out, r, (size_t)m * sizeof(double));
    res->f = f, res->val = val, res->iterations = it_out, res->code = code, res->nt = nt;
    release(&W, own, NW + 4);
    return 0;
}
