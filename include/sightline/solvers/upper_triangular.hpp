#pragma once
// Products and solves with an upper triangular, column-major n x n matrix U (the condensed
// Hessian's Riccati factor, H = U U'), for the sizes the RTI's QP has (n = 40 to a few
// hundred). Eigen's triangular kernels split U into panels of 8 columns and hand each panel's
// rectangle to its general matrix-vector kernel, whose set-up dominates at these sizes
// (docs/performance-log.md, step 22). Here U^-1 x and U x take four
// columns per pass over the vector (one load and store of it per four columns) and leave the
// vectorisation of the inner loop to the compiler; U'^-1 x and U'x are a dot product with each
// column (Eigen's, vectorised: four columns per pass did not beat it).
// Only U's upper triangle and diagonal are read. Entries are combined in another order than
// Eigen's, so results agree with its triangularView() to round-off, not bitwise.

#include <type_traits>
#include <utility>

#include <Eigen/Core>

namespace sightline::upper_triangular {

// The raw loops need U column-major and the vectors contiguous.
template <class Mat, class Vec>
constexpr void check_layout() {
  using M = std::remove_cvref_t<Mat>;
  using V = std::remove_cvref_t<Vec>;
  static_assert(!(M::Flags & Eigen::RowMajorBit), "upper_triangular: U must be column-major");
  static_assert(M::InnerStrideAtCompileTime == 1, "upper_triangular: U's columns must be contiguous");
  static_assert(V::InnerStrideAtCompileTime == 1, "upper_triangular: vectors must be contiguous");
  static_assert(std::is_same_v<typename M::Scalar, double> && std::is_same_v<typename V::Scalar, double>);
}

namespace detail {
// x_k = rest / U(k, k): by the division, or (dinv non-null) the product with dinv[k] = 1 / U(k, k).
// A substitution is a serial chain of these; a division's latency is several multiplies', and
// the reciprocals, all independent of each other, can be formed off the chain beforehand.
inline double over_diagonal(double rest, double ukk, const double* dinv, Eigen::Index k) {
  return dinv ? rest * dinv[k] : rest / ukk;
}

template <class Mat, class Vec>
void solve_in_place(const Mat& U, const double* dinv, Vec&& x) {
  check_layout<Mat, Vec>();
  const Eigen::Index n = x.size(), ld = U.outerStride();
  const double* u = U.data();
  double* __restrict v = x.data();
  Eigen::Index k = n - 1;
  for (; k >= 3; k -= 4) {
    const double* __restrict c0 = u + k * ld;
    const double* __restrict c1 = c0 - ld;
    const double* __restrict c2 = c1 - ld;
    const double* __restrict c3 = c2 - ld;
    const double a = over_diagonal(v[k], c0[k], dinv, k);
    const double b = over_diagonal(v[k - 1] - c0[k - 1] * a, c1[k - 1], dinv, k - 1);
    const double c = over_diagonal(v[k - 2] - c0[k - 2] * a - c1[k - 2] * b, c2[k - 2], dinv, k - 2);
    const double d = over_diagonal(v[k - 3] - c0[k - 3] * a - c1[k - 3] * b - c2[k - 3] * c, c3[k - 3], dinv, k - 3);
    v[k] = a;
    v[k - 1] = b;
    v[k - 2] = c;
    v[k - 3] = d;
    for (Eigen::Index i = 0; i < k - 3; ++i) v[i] -= (c0[i] * a + c1[i] * b) + (c2[i] * c + c3[i] * d);
  }
  for (; k >= 0; --k) {
    const double* __restrict c0 = u + k * ld;
    const double a = over_diagonal(v[k], c0[k], dinv, k);
    v[k] = a;
    for (Eigen::Index i = 0; i < k; ++i) v[i] -= c0[i] * a;
  }
}

template <class Mat, class Vec>
void transposed_solve_in_place(const Mat& U, const double* dinv, Vec&& x) {
  const Eigen::Index n = x.size();
  for (Eigen::Index k = 0; k < n; ++k)
    x.coeffRef(k) = over_diagonal(x.coeff(k) - U.col(k).head(k).dot(x.head(k)), U.coeff(k, k), dinv, k);
}
}  // namespace detail

/// x <- U^-1 x (back substitution by columns).
template <class Mat, class Vec>
void solve_in_place(const Mat& U, Vec&& x) {
  detail::solve_in_place(U, nullptr, std::forward<Vec>(x));
}
/// The same with dinv = the reciprocals of U's diagonal (a vector of at least x's length),
/// formed beforehand: no division on the substitution's chain.
template <class Mat, class D, class Vec>
void solve_in_place(const Mat& U, const D& dinv, Vec&& x) {
  eigen_assert(dinv.size() >= x.size());
  detail::solve_in_place(U, dinv.data(), std::forward<Vec>(x));
}

/// x <- U'^-1 x (forward substitution: a dot product with each column).
template <class Mat, class Vec>
void transposed_solve_in_place(const Mat& U, Vec&& x) {
  detail::transposed_solve_in_place(U, nullptr, std::forward<Vec>(x));
}
/// The same with dinv = the reciprocals of U's diagonal.
template <class Mat, class D, class Vec>
void transposed_solve_in_place(const Mat& U, const D& dinv, Vec&& x) {
  eigen_assert(dinv.size() >= x.size());
  detail::transposed_solve_in_place(U, dinv.data(), std::forward<Vec>(x));
}

/// out = U x (out must not be x): a sum of U's columns weighted by x.
template <class Mat, class In, class Out>
void times(const Mat& U, const In& x, Out&& out) {
  check_layout<Mat, In>();
  check_layout<Mat, Out>();
  const Eigen::Index n = x.size(), ld = U.outerStride();
  const double* u = U.data();
  const double* w = x.data();
  double* __restrict o = out.data();
  for (Eigen::Index i = 0; i < n; ++i) o[i] = 0.0;
  Eigen::Index k = 0;
  for (; k + 3 < n; k += 4) {
    const double* __restrict c0 = u + k * ld;
    const double* __restrict c1 = c0 + ld;
    const double* __restrict c2 = c1 + ld;
    const double* __restrict c3 = c2 + ld;
    const double a = w[k], b = w[k + 1], c = w[k + 2], d = w[k + 3];
    for (Eigen::Index i = 0; i <= k; ++i) o[i] += (c0[i] * a + c1[i] * b) + (c2[i] * c + c3[i] * d);
    o[k + 1] += (c1[k + 1] * b + c2[k + 1] * c) + c3[k + 1] * d;
    o[k + 2] += c2[k + 2] * c + c3[k + 2] * d;
    o[k + 3] += c3[k + 3] * d;
  }
  for (; k < n; ++k) {
    const double* __restrict c0 = u + k * ld;
    const double a = w[k];
    for (Eigen::Index i = 0; i <= k; ++i) o[i] += c0[i] * a;
  }
}

/// out = U' x (out must not be x): a dot product with each column.
template <class Mat, class In, class Out>
void transposed_times(const Mat& U, const In& x, Out&& out) {
  const Eigen::Index n = x.size();
  for (Eigen::Index k = 0; k < n; ++k) out.coeffRef(k) = U.col(k).head(k + 1).dot(x.head(k + 1));
}

}  // namespace sightline::upper_triangular
