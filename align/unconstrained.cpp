#include "align/unconstrained.h"

#include <cholmod.h>

#include <algorithm>
#include <utility>
#include <vector>

namespace maorl {

namespace {

using SparseColumns = std::vector<std::vector<std::pair<int32_t, double>>>;

// The upper triangle of K_YY + ridge I in compressed columns (K_YY is
// symmetric, so stored row j is column j), sorted by row within a column.
SparseColumns upper_triangle_with_ridge(const Aligner& a, double ridge) {
  const AlignState& s = a.state;
  const int64_t n = aligner_active_rows(a);
  SparseColumns columns((size_t)n);
  for (int64_t j = 0; j < n; ++j) {
    auto& column = columns[(size_t)j];
    if (j < a.dataset_count) {
      for (int64_t e = a.kyy_row_start[j]; e < a.kyy_row_start[j + 1]; ++e) {
        if (a.kyy_columns[e] <= j) column.emplace_back(a.kyy_columns[e], (double)a.kyy_values[e]);
      }
    }
    for (int32_t e = s.extension_head[j]; e >= 0; e = s.extension_next[e]) {
      if (s.extension_columns[e] <= j) column.emplace_back(s.extension_columns[e], (double)s.extension_values[e]);
    }
    std::sort(column.begin(), column.end());
    MAORL_ASSERT(!column.empty() && column.back().first == j);  // k(y, y) = 1 is always stored
    column.back().second += ridge;
  }
  return columns;
}

// Copies the columns into CHOLMOD's symmetric (upper) compressed-column form.
cholmod_sparse* to_cholmod(const SparseColumns& columns, cholmod_common* common) {
  const size_t n = columns.size();
  size_t nnz = 0;
  for (const auto& column : columns) nnz += column.size();
  cholmod_sparse* matrix = cholmod_allocate_sparse(n, n, nnz, 1, 1, 1, CHOLMOD_REAL, common);
  if (matrix == nullptr) return nullptr;
  int* column_start = static_cast<int*>(matrix->p);
  int* row_index = static_cast<int*>(matrix->i);
  double* values = static_cast<double*>(matrix->x);
  size_t at = 0;
  for (size_t j = 0; j < n; ++j) {
    column_start[j] = (int)at;
    for (const auto& [row, value] : columns[j]) {
      row_index[at] = row;
      values[at] = value;
      ++at;
    }
  }
  column_start[n] = (int)at;
  return matrix;
}

}  // namespace

Status aligner_unconstrained_optimum(const Aligner& a, double ridge, double* p_star_out) {
  if (!(ridge >= 0.0)) return Status::error("align: the ridge of the unconstrained optimum must be >= 0, got %g", ridge);
  const AlignState& s = a.state;
  const int64_t n = aligner_active_rows(a);
  const SparseColumns columns = upper_triangle_with_ridge(a, ridge);

  cholmod_common common;
  cholmod_start(&common);
  common.print = 0;
  cholmod_sparse* matrix = to_cholmod(columns, &common);
  if (matrix == nullptr) {
    cholmod_finish(&common);
    return Status::error("align: CHOLMOD could not allocate K_YY (%lld rows)", (long long)n);
  }
  cholmod_dense* rhs = cholmod_allocate_dense((size_t)n, 1, (size_t)n, CHOLMOD_REAL, &common);
  double* rhs_values = static_cast<double*>(rhs->x);
  for (int64_t i = 0; i < n; ++i) rhs_values[i] = s.linear_term[i];  // K_XY^T p_pi

  Status status = Status::ok();
  cholmod_factor* factor = cholmod_analyze(matrix, &common);  // analyse once ...
  if (factor == nullptr || !cholmod_factorize(matrix, factor, &common) || common.status != CHOLMOD_OK ||
      factor->minor < (size_t)n) {
    status = Status::error(
        "align: K_YY + %g I is not positive definite to CHOLMOD (%lld rows); raise the ridge", ridge, (long long)n);
  } else {
    cholmod_dense* solution = cholmod_solve(CHOLMOD_A, factor, rhs, &common);  // ... factorise, solve
    if (solution == nullptr) {
      status = Status::error("align: CHOLMOD failed to solve for the unconstrained optimum");
    } else {
      const double* x = static_cast<const double*>(solution->x);
      for (int64_t i = 0; i < n; ++i) p_star_out[i] = x[i];
      cholmod_free_dense(&solution, &common);
    }
  }
  if (factor != nullptr) cholmod_free_factor(&factor, &common);
  cholmod_free_dense(&rhs, &common);
  cholmod_free_sparse(&matrix, &common);
  cholmod_finish(&common);
  return status;
}

}  // namespace maorl
