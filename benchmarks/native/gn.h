/* The C twin of synth/solvers/_kernels.py's gn_loop (benchmark only: benchmarks/native.py).
 *
 * The arrays are those of synth.solvers.compiled.arrays(fk) (K[0..17]), read in place; BLAS/LAPACK
 * are called through function pointers to numpy's own OpenBLAS (scipy-openblas64, ILP64, Fortran
 * interface: every argument a pointer), the very routines the numba kernel binds. */
#ifndef NATSYNTH_GN_H
#define NATSYNTH_GN_H

#include <stdint.h>

typedef void (*nk_dsyrk_t)(const char *, const char *, const int64_t *, const int64_t *, const double *,
                           const double *, const int64_t *, const double *, double *, const int64_t *);
typedef void (*nk_dgesv_t)(const int64_t *, const int64_t *, double *, const int64_t *, int64_t *, double *,
                           const int64_t *, int64_t *);
typedef void (*nk_dgemv_t)(const char *, const int64_t *, const int64_t *, const double *, const double *,
                           const int64_t *, const double *, const int64_t *, const double *, double *,
                           const int64_t *);
typedef double (*nk_ddot_t)(const int64_t *, const double *, const int64_t *, const double *, const int64_t *);

typedef struct {
    nk_dsyrk_t dsyrk;
    nk_dgesv_t dgesv;
    nk_dgemv_t dgemv;
    nk_ddot_t ddot;
} nk_blas;

/* K of compiled.arrays: the fused kernel's flat arrays and their sizes */
typedef struct {
    const int64_t *fcols; const double *fvals; const int64_t *fid; int64_t nnz;  /* K[0..2] */
    const double *fconst; int64_t nf;                                            /* K[3] */
    const int64_t *sp_func; const int64_t *sp_src; int64_t nsp;                  /* K[4], K[5] */
    const int64_t *F; int64_t D, T;                                              /* K[6] (D, T) */
    const double *coef; const int64_t *trow; int64_t m;                          /* K[7], K[8], K[9] */
    const int64_t *e_q; const double *e_u; const int64_t *e_fac; const int64_t *e_dense; int64_t ne;
    int polynomial;                                                              /* K[10..14] */
    const int64_t *mfid; const int64_t *mcols; const double *mvals; int64_t nm;  /* K[15..17] */
} nk_kernel;

/* gn_loop's outputs (the caller allocates x_out (nx), r_out (m), X ((max_iter+1) nx), Fs (max_iter+1)) */
typedef struct {
    double f, val;
    int64_t iterations, code, nt;
} nk_result;

/* 0, or -1 when a work array could not be allocated */
int nk_gn_loop(const nk_blas *B, const nk_kernel *K, const double *x0, int64_t nx, const double *consts,
               int64_t nc, const double *lower, const double *upper, const double *ts, int64_t n, int use_along,
               double tol, int64_t max_iter, double ftol, double xtol, double cap, double floor_,
               double *x_out, double *r_out, double *X, double *Fs, nk_result *res);

#endif
