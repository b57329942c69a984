/* Dense dual active-set QP for small problems (Goldfarb-Idnani dual method), exo_opt.
 *
 *   minimize   1/2 x'Hx + f'x
 *   subject to Ae x = be  (me rows, row-major me x n),   lo <= x <= hi
 *
 * H symmetric positive definite (row-major n x n). The equality rows are always in the
 * active set; bounds enter and leave it. Each active constraint i has a normal n_i and a
 * right-hand side b_i (n_i'x = b_i on the active set): equality row e: (Ae[e], be[e]);
 * lower bound of x_j: (e_j, lo_j); upper bound: (-e_j, -hi_j). Stationarity:
 * Hx + f = sum_i n_i u_i with u_i >= 0 for the bounds. The active normals stay linearly
 * independent; their count k <= n (a bound whose normal has less than ~3e-5 of its H^-1
 * norm outside their span, z'n_p <= 1e-9 n_p'H^-1 n_p, counts as dependent: a nearly
 * singular active set would return garbage).
 *
 * ws[j] (in/out): 0 free, 1 at lower bound, 2 at upper bound - the warm start; dropped
 * bound by bound (most negative multiplier first) until the start is dual feasible.
 * Returns 0 solved, 1 primal infeasible, 2 iteration limit, 3 failed (H not positive
 * definite or dependent equality rows). iters: active-set changes.
 */
#include <math.h>
#include <string.h>
#include "dense_chol.h"

#define DQP_NMAX 16

typedef struct {
  int n, me, k;
  int act[DQP_NMAX];
  double u[DQP_NMAX];
  double Hi[DQP_NMAX * DQP_NMAX];   /* H^-1 */
  double N[DQP_NMAX * DQP_NMAX];    /* column c = normal of act[c] (n entries, column-major) */
  double HN[DQP_NMAX * DQP_NMAX];   /* H^-1 N */
  double L[DQP_NMAX * DQP_NMAX];    /* Cholesky of M = N' H^-1 N (row-major, lower) */
} dqp_ws;

static void normal(const dqp_ws* w, const double* Ae, int id, double* v) {
  int n = w->n, me = w->me;
  if (id < me) { memcpy(v, Ae + id * n, sizeof(double) * n); return; }
  memset(v, 0, sizeof(double) * n);
  if (id < me + n) v[id - me] = 1.0; else v[id - me - n] = -1.0;
}

static double rhs(const dqp_ws* w, const double* be, const double* lo, const double* hi, int id) {
  int n = w->n, me = w->me;
  if (id < me) return be[id];
  if (id < me + n) return lo[id - me];
  return -hi[id - me - n];
}

/* N, HN and the Cholesky factor of M for the current active set; 1 if M is singular. */
static int factor(dqp_ws* w, const double* Ae) {
  int n = w->n, k = w->k, a, b, i, j;
  double M[DQP_NMAX * DQP_NMAX];
  for (a = 0; a < k; ++a) {
    double* col = w->N + a * n;
    normal(w, Ae, w->act[a], col);
    for (i = 0; i < n; ++i) {
      double s = 0.0;
      for (j = 0; j < n; ++j) s += w->Hi[i * n + j] * col[j];
      w->HN[a * n + i] = s;
    }
  }
  for (a = 0; a < k; ++a)
    for (b = 0; b <= a; ++b) {
      double s = 0.0;
      for (i = 0; i < n; ++i) s += w->N[a * n + i] * w->HN[b * n + i];
      M[a * k + b] = M[b * k + a] = s;
    }
  return k > 0 ? dense_chol(k, M, w->L) : 0;
}

/* x and u of the equality-constrained QP on the active set. */
static void eqp(dqp_ws* w, const double* f, const double* be, const double* lo, const double* hi, double* x) {
  int n = w->n, k = w->k, a, i, j;
  double Hf[DQP_NMAX];
  for (i = 0; i < n; ++i) {
    double s = 0.0;
    for (j = 0; j < n; ++j) s += w->Hi[i * n + j] * f[j];
    Hf[i] = s;
  }
  for (a = 0; a < k; ++a) {
    double s = rhs(w, be, lo, hi, w->act[a]);
    for (i = 0; i < n; ++i) s += w->N[a * n + i] * Hf[i];
    w->u[a] = s;
  }
  if (k) dense_chol_solve(k, w->L, w->u);
  for (i = 0; i < n; ++i) {
    double s = -Hf[i];
    for (a = 0; a < k; ++a) s += w->HN[a * n + i] * w->u[a];
    x[i] = s;
  }
}

static void drop(dqp_ws* w, int a) {
  int c;
  for (c = a; c + 1 < w->k; ++c) { w->act[c] = w->act[c + 1]; w->u[c] = w->u[c + 1]; }
  w->k -= 1;
}

int exo_dqp_solve(int n, int me, const double* H, const double* f, const double* Ae, const double* be,
                  const double* lo, const double* hi, double* x, int* ws, int max_iter, double tol, int* iters) {
  dqp_ws w;
  double Lh[DQP_NMAX * DQP_NMAX], np_[DQP_NMAX], Hnp[DQP_NMAX], z[DQP_NMAX], r[DQP_NMAX];
  int i, j, a, it = 0, status = 0;
  *iters = 0;
  if (n > DQP_NMAX || me > n || n < 1) return 3;
  w.n = n; w.me = me;
  {
    int diag = 1;
    for (i = 0; i < n && diag; ++i)
      for (j = 0; j < n; ++j) if (i != j && H[i * n + j] != 0.0) { diag = 0; break; }
    if (diag) {                       /* diagonal H: H^-1 directly */
      memset(w.Hi, 0, sizeof(double) * n * n);
      for (i = 0; i < n; ++i) {
        if (!(H[i * n + i] > 0.0)) return 3;
        w.Hi[i * n + i] = 1.0 / H[i * n + i];
      }
    } else {
      if (dense_chol(n, H, Lh)) return 3;
      for (j = 0; j < n; ++j) {       /* H^-1 column by column */
        double e[DQP_NMAX];
        memset(e, 0, sizeof(double) * n);
        e[j] = 1.0;
        dense_chol_solve(n, Lh, e);
        for (i = 0; i < n; ++i) w.Hi[i * n + j] = e[i];
      }
    }
  }
  /* warm start: equality rows, then the bounds of ws */
  w.k = 0;
  for (i = 0; i < me; ++i) w.act[w.k++] = i;
  for (j = 0; j < n && w.k < n; ++j)
    if (ws[j] == 1) w.act[w.k++] = me + j;
    else if (ws[j] == 2) w.act[w.k++] = me + n + j;
  if (factor(&w, Ae)) {
    w.k = me;
    if (factor(&w, Ae)) return 3;
  }
  eqp(&w, f, be, lo, hi, x);
  for (;;) {                          /* dual feasibility of the start */
    int worst = -1;
    double umin = 0.0;
    for (a = me; a < w.k; ++a) if (w.u[a] < umin) { umin = w.u[a]; worst = a; }
    if (worst < 0) break;
    drop(&w, worst);
    factor(&w, Ae);
    eqp(&w, f, be, lo, hi, x);
    ++it;
  }
  for (;;) {
    int p = -1, kdrop;
    double vmax = tol, up = 0.0, bp;
    char isact[2 * DQP_NMAX];
    memset(isact, 0, sizeof isact);
    for (a = me; a < w.k; ++a) isact[w.act[a] - me] = 1;
    for (j = 0; j < n; ++j) {         /* most violated bound */
      if (!isact[j] && lo[j] - x[j] > vmax) { vmax = lo[j] - x[j]; p = me + j; }
      if (!isact[n + j] && x[j] - hi[j] > vmax) { vmax = x[j] - hi[j]; p = me + n + j; }
    }
    if (p < 0) break;
    normal(&w, Ae, p, np_);
    bp = rhs(&w, be, lo, hi, p);
    for (i = 0; i < n; ++i) {
      double s = 0.0;
      for (j = 0; j < n; ++j) s += w.Hi[i * n + j] * np_[j];
      Hnp[i] = s;
    }
    for (;;) {                        /* step on constraint p until it is active */
      double zn = 0.0, nHn = 0.0, t1 = INFINITY, t;
      if (++it > max_iter) { status = 2; goto done; }
      for (a = 0; a < w.k; ++a) {
        double s = 0.0;
        for (i = 0; i < n; ++i) s += w.N[a * n + i] * Hnp[i];
        r[a] = s;
      }
      if (w.k) dense_chol_solve(w.k, w.L, r);
      for (i = 0; i < n; ++i) {
        double s = Hnp[i];
        for (a = 0; a < w.k; ++a) s -= w.HN[a * n + i] * r[a];
        z[i] = s;
        zn += np_[i] * s;
        nHn += np_[i] * Hnp[i];
      }
      kdrop = -1;
      for (a = me; a < w.k; ++a)
        if (r[a] > 1e-14 && w.u[a] / r[a] < t1) { t1 = w.u[a] / r[a]; kdrop = a; }
      if (zn <= 1e-9 * nHn) {         /* n_p depends on the active normals: dual step */
        if (kdrop < 0) { status = 1; goto done; }
        for (a = 0; a < w.k; ++a) w.u[a] -= t1 * r[a];
        up += t1;
        drop(&w, kdrop);
        factor(&w, Ae);
        continue;
      }
      {
        double s = 0.0;
        for (i = 0; i < n; ++i) s += np_[i] * x[i];
        t = (bp - s) / zn;
      }
      if (t1 < t) t = t1; else kdrop = -1;
      for (i = 0; i < n; ++i) x[i] += t * z[i];
      for (a = 0; a < w.k; ++a) w.u[a] -= t * r[a];
      up += t;
      if (kdrop >= 0) { drop(&w, kdrop); factor(&w, Ae); continue; }
      w.act[w.k] = p; w.u[w.k] = up; w.k += 1;
      if (factor(&w, Ae)) { status = 3; goto done; }
      break;
    }
  }
  eqp(&w, f, be, lo, hi, x);          /* clean x of the accumulated steps */
done:
  for (j = 0; j < n; ++j) ws[j] = 0;
  for (a = me; a < w.k; ++a) {
    int id = w.act[a] - me;
    if (id < n) ws[id] = 1; else ws[id - n] = 2;
  }
  *iters = it;
  return status;
}
