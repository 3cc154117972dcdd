// The unconstrained optimum p* = K_YY^{-1} K_XY^T p_pi (Eq. 4.6, §3.5.1), a
// diagnostic that says how far projected gradient descent is from the
// minimiser of L without the simplex constraints.
//
// Solved by CHOLMOD sparse Cholesky of K_YY + ridge I (the ridge keeps the
// factorisation defined when K_YY is only semi-definite, e.g. duplicate rows).
// This is NOT part of the per-step path: CHOLMOD allocates on the heap here,
// and only here.
#pragma once

#include "align/aligner.h"

namespace maorl {

// Writes aligner_active_rows(aligner) values of p* to p_star_out.
Status aligner_unconstrained_optimum(const Aligner& aligner, double ridge, double* p_star_out);

}  // namespace maorl
