/* Dense dual active-set QP with general inequality rows (Goldfarb-Idnani dual method), exo_opt.
 *
 *   minimize   1/2 x'Hx + f'x
 *   subject to l <= A x <= u        (m rows, row-major m x n; l_i = u_i: equality row)
 *
 * H symmetric positive definite (n x n). Each row i is two half-spaces: lower a_i'x >= l_i
 * (normal a_i, right-hand side l_i) and upper -a_i'x >= -u_i (normal -a_i, rhs -u_i); a
 * bound beyond +-1e19 is absent. Equality rows are always active with a free multiplier.
 * Stationarity on the active set: Hx + f = sum_c n_c w_c, w_c >= 0 for inequalities.
 *
 * The workspace keeps between calls: the factor of H (H^-1, recomputed only when H
 * changes: compared entry by entry), the active set of the previous solve (warm start:
 * rows dropped most-negative-multiplier first until the start is dual feasible), the
 * iteration cap and the tolerance. The active normals stay linearly independent (k <= n);
 * every factorization of M = N'H^-1 N is recomputed densely (k <= 16: a few hundred flops).
 *
 * A half-space whose normal has less than ~3e-5 of its (H^-1) norm outside the span of the
 * active normals (z'n_p <= 1e-9 n_p'H^-1 n_p) counts as dependent on them, and the solution
 * is checked against every row (1e3 tol, relative): a nearly singular active set cannot
 * return a "solved" point that violates a row.
 *
 * Status: 0 solved, 1 primal infeasible, 2 iteration cap reached (x is the last dual-
 * feasible iterate), 3 failed (H not positive definite, dependent equality rows or a
 * numerically singular active set),
 * 4 invalid input (NaN, l > u, sizes).  y: row multipliers in OSQP's sign convention
 * (Hx + f + A'y = 0; y_i > 0 at an upper bound, < 0 at a lower bound).
 */
#include <math.h>
#include <string.h>
#include "dense_chol.h"

#define DQPG_NMAX 16
#define DQPG_MMAX 64
#define DQPG_INF 1e19

typedef struct {
  int n, m, max_iter, iters, h_ready, h_diag, nnz_P, nnz_A;
  double tol;
  int P_row[DQPG_NMAX * DQPG_NMAX], P_col[DQPG_NMAX * DQPG_NMAX];
  int A_row[DQPG_MMAX * DQPG_NMAX], A_col[DQPG_MMAX * DQPG_NMAX];
  int ws[DQPG_MMAX];                 /* 0 inactive, 1 lower, 2 upper, 3 equality */
  int k, act[DQPG_NMAX], eq[DQPG_NMAX];
  double w[DQPG_NMAX];
  double H[DQPG_NMAX * DQPG_NMAX], Hi[DQPG_NMAX * DQPG_NMAX];
  double Hd[DQPG_NMAX * DQPG_NMAX], Ad[DQPG_MMAX * DQPG_NMAX];  /* scatter buffers */
  double N[DQPG_NMAX * DQPG_NMAX], HN[DQPG_NMAX * DQPG_NMAX], L[DQPG_NMAX * DQPG_NMAX];
} exo_dqpg_work;

long exo_dqpg_size(void) { return (long)sizeof(exo_dqpg_work); }

/* H^-1 of a new H (diagonal: directly; else by Cholesky); skipped when H is unchanged. */
static int g_hessian(exo_dqpg_work* w, const double* H) {
  int n = w->n, i, j, diag = 1;
  double Lh[DQPG_NMAX * DQPG_NMAX];
  if (w->h_ready && memcmp(H, w->H, sizeof(double) * n * n) == 0) return 0;
  w->h_ready = 0;
  for (i = 0; i < n * n; ++i) if (!isfinite(H[i])) return 4;
  for (i = 0; i < n && diag; ++i)
    for (j = 0; j < n; ++j) if (i != j && H[i * n + j] != 0.0) { diag = 0; break; }
  if (diag) {
    memset(w->Hi, 0, sizeof(double) * n * n);
    for (i = 0; i < n; ++i) {
      if (!(H[i * n + i] > 0.0)) return 3;
      w->Hi[i * n + i] = 1.0 / H[i * n + i];
    }
  } else {
    if (dense_chol(n, H, Lh)) return 3;
    for (j = 0; j < n; ++j) {
      double e[DQPG_NMAX];
      memset(e, 0, sizeof(double) * n);
      e[j] = 1.0;
      dense_chol_solve(n, Lh, e);
      for (i = 0; i < n; ++i) w->Hi[i * n + j] = e[i];
    }
  }
  memcpy(w->H, H, sizeof(double) * n * n);
  w->h_diag = diag;
  w->h_ready = 1;
  return 0;
}

/* out = H^-1 v (n entries; the diagonal of H^-1 alone when H is diagonal) */
static void g_hinv(const exo_dqpg_work* w, const double* v, double* out) {
  int n = w->n, i, j;
  if (w->h_diag) {
    for (i = 0; i < n; ++i) out[i] = w->Hi[i * n + i] * v[i];
    return;
  }
  for (i = 0; i < n; ++i) {
    double s = 0.0;
    for (j = 0; j < n; ++j) s += w->Hi[i * n + j] * v[j];
    out[i] = s;
  }
}

/* normal and rhs of half-space id = 2 row + side (side 0 lower, 1 upper) */
static double g_normal(const exo_dqpg_work* w, const double* A, const double* l, const double* u, int id,
                       double* v) {
  int n = w->n, r = id >> 1, i;
  if (id & 1) {
    for (i = 0; i < n; ++i) v[i] = -A[r * n + i];
    return -u[r];
  }
  memcpy(v, A + r * n, sizeof(double) * n);
  return l[r];
}

static int g_factor(exo_dqpg_work* w, const double* A, const double* l, const double* u) {
  int n = w->n, k = w->k, a, b, i, j;
  double M[DQPG_NMAX * DQPG_NMAX];
  for (a = 0; a < k; ++a) {
    double* col = w->N + a * n;
    g_normal(w, A, l, u, w->act[a], col);
    g_hinv(w, col, w->HN + a * n);
  }
  for (a = 0; a < k; ++a)
    for (b = 0; b <= a; ++b) {
      double s = 0.0;
      for (i = 0; i < n; ++i) s += w->N[a * n + i] * w->HN[b * n + i];
      M[a * k + b] = M[b * k + a] = s;
    }
  return k > 0 ? dense_chol(k, M, w->L) : 0;
}

/* minimizer x and multipliers w on the active set (equality-constrained QP) */
static void g_eqp(exo_dqpg_work* w, const double* f, const double* A, const double* l, const double* u,
                  double* x) {
  int n = w->n, k = w->k, a, i, j;
  double Hf[DQPG_NMAX], v[DQPG_NMAX];
  g_hinv(w, f, Hf);
  for (a = 0; a < k; ++a) {
    double s = g_normal(w, A, l, u, w->act[a], v);
    for (i = 0; i < n; ++i) s += w->N[a * n + i] * Hf[i];
    w->w[a] = s;
  }
  if (k) dense_chol_solve(k, w->L, w->w);
  for (i = 0; i < n; ++i) {
    double s = -Hf[i];
    for (a = 0; a < k; ++a) s += w->HN[a * n + i] * w->w[a];
    x[i] = s;
  }
}

static void g_drop(exo_dqpg_work* w, int a) {
  int c;
  for (c = a; c + 1 < w->k; ++c) { w->act[c] = w->act[c + 1]; w->eq[c] = w->eq[c + 1]; w->w[c] = w->w[c + 1]; }
  w->k -= 1;
}

int exo_dqpg_init(exo_dqpg_work* w, int n, int m, int max_iter, double tol) {
  if (n < 1 || n > DQPG_NMAX || m < 0 || m > DQPG_MMAX || max_iter < 1 || !(tol > 0.0)) return 4;
  memset(w, 0, sizeof *w);
  w->n = n; w->m = m; w->max_iter = max_iter; w->tol = tol;
  return 0;
}

/* The sparsity patterns of P (upper triangle) and A for exo_dqpg_solve_values. */
int exo_dqpg_pattern(exo_dqpg_work* w, int nnz_P, const long* P_row, const long* P_col, int nnz_A,
                     const long* A_row, const long* A_col) {
  int k;
  if (nnz_P > w->n * w->n || nnz_A > w->m * w->n || nnz_P < 0 || nnz_A < 0) return 4;
  for (k = 0; k < nnz_P; ++k) {
    if (P_row[k] < 0 || P_row[k] >= w->n || P_col[k] < 0 || P_col[k] >= w->n) return 4;
    w->P_row[k] = (int)P_row[k]; w->P_col[k] = (int)P_col[k];
  }
  for (k = 0; k < nnz_A; ++k) {
    if (A_row[k] < 0 || A_row[k] >= w->m || A_col[k] < 0 || A_col[k] >= w->n) return 4;
    w->A_row[k] = (int)A_row[k]; w->A_col[k] = (int)A_col[k];
  }
  w->nnz_P = nnz_P; w->nnz_A = nnz_A;
  return 0;
}

void exo_dqpg_reset(exo_dqpg_work* w) { memset(w->ws, 0, sizeof w->ws); w->h_ready = 0; }

const int* exo_dqpg_active(const exo_dqpg_work* w) { return w->ws; }

int exo_dqpg_iterations(const exo_dqpg_work* w) { return w->iters; }

int exo_dqpg_solve(exo_dqpg_work* w, const double* H, const double* f, const double* A, const double* l,
                   const double* u, double* x, double* y) {
  int n = w->n, m = w->m, i, j, a, it = 0, status = 0, st;
  double np_[DQPG_NMAX], Hnp[DQPG_NMAX], z[DQPG_NMAX], r[DQPG_NMAX];
  w->iters = 0;
  for (i = 0; i < n; ++i) if (!isfinite(f[i])) goto invalid;
  for (i = 0; i < m; ++i) {
    if (isnan(l[i]) || isnan(u[i]) || l[i] > u[i]) goto invalid;
    for (j = 0; j < n; ++j) if (!isfinite(A[i * n + j])) goto invalid;
  }
  st = g_hessian(w, H);
  if (st) { status = st; goto fail; }
  /* start: equality rows, then the rows active at the previous solve */
  w->k = 0;
  for (i = 0; i < m && w->k < n; ++i)
    if (l[i] == u[i] && l[i] > -DQPG_INF && u[i] < DQPG_INF) { w->act[w->k] = 2 * i; w->eq[w->k++] = 1; }
  {                                  /* one factorization when the warm rows are independent */
    int ke = w->k;
    for (i = 0; i < m && w->k < n; ++i) {
      if (l[i] == u[i]) continue;
      if (w->ws[i] == 1 && l[i] > -DQPG_INF) { w->act[w->k] = 2 * i; w->eq[w->k++] = 0; }
      else if (w->ws[i] == 2 && u[i] < DQPG_INF) { w->act[w->k] = 2 * i + 1; w->eq[w->k++] = 0; }
    }
    if (g_factor(w, A, l, u)) {
      if (w->k == ke) { status = 3; goto fail; }
      w->k = ke;                     /* the warm rows are dropped; the equalities alone */
      if (g_factor(w, A, l, u)) { status = 3; goto fail; }
    }
  }
  g_eqp(w, f, A, l, u, x);
  for (;;) {                          /* dual feasibility of the warm start */
    int worst = -1;
    double wmin = 0.0;
    for (a = 0; a < w->k; ++a) if (!w->eq[a] && w->w[a] < wmin) { wmin = w->w[a]; worst = a; }
    if (worst < 0) break;
    g_drop(w, worst);
    g_factor(w, A, l, u);
    g_eqp(w, f, A, l, u, x);
  }
  for (;;) {
    int p = -1, kdrop;
    double vmax = w->tol, wp = 0.0, bp;
    char side[DQPG_MMAX];
    memset(side, 0, (size_t)m);
    for (a = 0; a < w->k; ++a) side[w->act[a] >> 1] = 1;
    for (i = 0; i < m; ++i) {        /* most violated half-space */
      double s = 0.0;
      if (side[i]) continue;
      for (j = 0; j < n; ++j) s += A[i * n + j] * x[j];
      if (l[i] > -DQPG_INF && l[i] - s > vmax) { vmax = l[i] - s; p = 2 * i; }
      if (u[i] < DQPG_INF && s - u[i] > vmax) { vmax = s - u[i]; p = 2 * i + 1; }
    }
    if (p < 0) break;
    bp = g_normal(w, A, l, u, p, np_);
    g_hinv(w, np_, Hnp);
    for (;;) {                        /* step on half-space p until it is active */
      double zn = 0.0, nHn = 0.0, t1 = INFINITY, t;
      if (++it > w->max_iter) { status = 2; goto done; }
      for (a = 0; a < w->k; ++a) {
        double s = 0.0;
        for (i = 0; i < n; ++i) s += w->N[a * n + i] * Hnp[i];
        r[a] = s;
      }
      if (w->k) dense_chol_solve(w->k, w->L, r);
      for (i = 0; i < n; ++i) {
        double s = Hnp[i];
        for (a = 0; a < w->k; ++a) s -= w->HN[a * n + i] * r[a];
        z[i] = s;
        zn += np_[i] * s;
        nHn += np_[i] * Hnp[i];
      }
      kdrop = -1;
      for (a = 0; a < w->k; ++a)
        if (!w->eq[a] && r[a] > 1e-14 && w->w[a] / r[a] < t1) { t1 = w->w[a] / r[a]; kdrop = a; }
      if (zn <= 1e-9 * nHn) {         /* n_p depends on the active normals: dual step only */
        if (kdrop < 0) { status = 1; goto done; }
        for (a = 0; a < w->k; ++a) w->w[a] -= t1 * r[a];
        wp += t1;
        g_drop(w, kdrop);
        g_factor(w, A, l, u);
        continue;
      }
      {
        double s = 0.0;
        for (i = 0; i < n; ++i) s += np_[i] * x[i];
        t = (bp - s) / zn;
      }
      if (t1 < t) t = t1; else kdrop = -1;
      for (i = 0; i < n; ++i) x[i] += t * z[i];
      for (a = 0; a < w->k; ++a) w->w[a] -= t * r[a];
      wp += t;
      if (kdrop >= 0) { g_drop(w, kdrop); g_factor(w, A, l, u); continue; }
      w->act[w->k] = p; w->eq[w->k] = 0; w->w[w->k] = wp; w->k += 1;
      if (g_factor(w, A, l, u)) { status = 3; goto done; }
      break;
    }
  }
  g_eqp(w, f, A, l, u, x);           /* x and w from the final active set */
  for (i = 0; i < m; ++i) {          /* a numerically singular active set shows as a violated row */
    double s = 0.0;
    for (j = 0; j < n; ++j) s += A[i * n + j] * x[j];
    if (s < l[i] - 1e3 * w->tol * (1.0 + fabs(l[i])) || s > u[i] + 1e3 * w->tol * (1.0 + fabs(u[i]))) {
      status = 3;
      break;
    }
  }
done:
  for (i = 0; i < m; ++i) { w->ws[i] = 0; y[i] = 0.0; }
  for (a = 0; a < w->k; ++a) {
    int row = w->act[a] >> 1;
    if (w->eq[a]) { w->ws[row] = 3; y[row] = -w->w[a]; }
    else if (w->act[a] & 1) { w->ws[row] = 2; y[row] = w->w[a]; }
    else { w->ws[row] = 1; y[row] = -w->w[a]; }
  }
  w->iters = it;
  return status;
invalid:
  status = 4;
fail:
  for (i = 0; i < m; ++i) { w->ws[i] = 0; y[i] = 0.0; }
  for (i = 0; i < n; ++i) x[i] = 0.0;
  w->iters = it;
  return status;
}

/* The same with P (upper triangle) and A as values in the pattern order of exo_dqpg_pattern
 * (OSQP's column-major order: what a controller's pre function produces). */
int exo_dqpg_solve_values(exo_dqpg_work* w, const double* Px, const double* q, const double* Ax,
                          const double* l, const double* u, double* x, double* y) {
  int n = w->n, k;
  memset(w->Hd, 0, sizeof(double) * n * n);
  memset(w->Ad, 0, sizeof(double) * w->m * n);
  for (k = 0; k < w->nnz_P; ++k) {
    int r = w->P_row[k], c = w->P_col[k];
    w->Hd[r * n + c] = Px[k];
    w->Hd[c * n + r] = Px[k];
  }
  for (k = 0; k < w->nnz_A; ++k) w->Ad[w->A_row[k] * n + w->A_col[k]] = Ax[k];
  return exo_dqpg_solve(w, w->Hd, q, w->Ad, l, u, x, y);
}

/* exo_dqpg_solve_values for a controller step: also writes the OSQP status value the step
 * program expects (solved 1, primal infeasible 3, otherwise unsolved 11) into *status and
 * the iterations into *iters (as doubles); returns the C status. */
int exo_dqpg_solve_report(exo_dqpg_work* w, const double* Px, const double* q, const double* Ax,
                          const double* l, const double* u, double* x, double* y, double* status, double* iters) {
  int st = exo_dqpg_solve_values(w, Px, q, Ax, l, u, x, y);
  *status = st == 0 ? 1.0 : (st == 1 ? 3.0 : 11.0);
  *iters = (double)w->iters;
  return st;
}

/* One controller step of a program on this solver, for callers outside C (one call instead
 * of three): pre (a CasADi-generated function) writes the QP data, the QPs of the fallback
 * chain read it (k + 1 only after k is primal infeasible) and write z and the status (OSQP
 * values and iterations, 2 nq entries), post reads them. Each exo_call holds a generated
 * function and its argument, result and work buffers. Returns 0, or -1 if a generated
 * function reports an error. */
typedef int (*exo_casadi_fn)(const double** arg, double** res, long long* iw, double* w, int mem);
typedef struct {
  exo_casadi_fn fn;
  const double** arg;
  double** res;
  long long* iw;
  double* w;
} exo_call;

int exo_dqpg_program_step(const exo_call* pre, exo_dqpg_work* const* qps, const double* const* data, int nq,
                          double* z, double* y, double* status, const exo_call* post) {
  int k;
  if (pre->fn(pre->arg, pre->res, pre->iw, pre->w, 0)) return -1;
  if (nq > 1)
    for (k = 0; k < nq; ++k) { status[k] = -1.0; status[nq + k] = 0.0; }
  for (k = 0; k < nq; ++k) {
    const double* const* d = data + 5 * k;
    int st = exo_dqpg_solve_report(qps[k], d[0], d[1], d[2], d[3], d[4], z, y, &status[k], &status[nq + k]);
    if (st != 1) break;
  }
  if (post->fn(post->arg, post->res, post->iw, post->w, 0)) return -1;
  return 0;
}
