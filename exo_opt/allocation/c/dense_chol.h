/* Dense Cholesky factorization and solve for the small QP solvers of exo_opt (row-major).
 *
 *   dense_chol:       A = L L' (lower L), A symmetric n x n; returns 1 when a pivot is not
 *                     positive (relative 1e-13 of the diagonal): A is not positive definite.
 *   dense_chol_solve: b <- A^-1 b from L (forward, then backward substitution), in place.
 */
#ifndef EXO_DENSE_CHOL_H
#define EXO_DENSE_CHOL_H
#include <math.h>

static int dense_chol(int n, const double* A, double* L) {
  int i, j, c;
  for (i = 0; i < n; ++i)
    for (j = 0; j <= i; ++j) {
      double s = A[i * n + j];
      for (c = 0; c < j; ++c) s -= L[i * n + c] * L[j * n + c];
      if (i == j) {
        if (!(s > 1e-13 * (fabs(A[i * n + i]) + 1e-300))) return 1;
        L[i * n + i] = sqrt(s);
      } else {
        L[i * n + j] = s / L[j * n + j];
      }
    }
  return 0;
}

static void dense_chol_solve(int n, const double* L, double* b) {
  int i, c;
  for (i = 0; i < n; ++i) {
    double s = b[i];
    for (c = 0; c < i; ++c) s -= L[i * n + c] * b[c];
    b[i] = s / L[i * n + i];
  }
  for (i = n - 1; i >= 0; --i) {
    double s = b[i];
    for (c = i + 1; c < n; ++c) s -= L[c * n + i] * b[c];
    b[i] = s / L[i * n + i];
  }
}
#endif
