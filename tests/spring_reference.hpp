// The static equilibrium of a spring network in double (tests only): the
// free nodes where every spring's k (|x_ab| - L) plus a given load per node
// sums to zero, the pinned nodes held.  Newton's method on the forces with
// the exact spring Jacobian and Eigen's SparseLU (the Jacobian of a sagging
// membrane is symmetric but indefinite where a spring is compressed), from a
// start near the answer (the device's): what a settled cloth must match.
#pragma once

#include "stages/cloth.hpp"

#include <Eigen/Dense>
#include <Eigen/Sparse>
#include <Eigen/SparseLU>

#include <cmath>
#include <vector>

namespace soak_test {

struct StaticSolution {
  std::vector<Eigen::Vector3d> x;
  double residual = 0;  // the largest force left on a free node, N
  int iterations = 0;
};

inline double spring_k(const soak::ClothParams& p, soak::SpringKind kind) {
  return kind == soak::SpringKind::Stretch ? p.k_stretch : kind == soak::SpringKind::Shear ? p.k_shear : p.k_bend;
}

inline StaticSolution static_equilibrium(const std::vector<soak::Spring>& springs, const soak::ClothParams& p,
                                         const std::vector<bool>& pinned, std::vector<Eigen::Vector3d> x,
                                         const std::vector<Eigen::Vector3d>& load) {
  using Vec = Eigen::Vector3d;
  const size_t n = x.size();
  std::vector<int> dof(n, -1);
  int nd = 0;
  for (size_t i = 0; i < n; ++i)
    if (!pinned[i]) dof[i] = nd++;
  StaticSolution out;
  for (int it = 0; it < 50; ++it) {
    Eigen::VectorXd R = Eigen::VectorXd::Zero(3 * nd);
    std::vector<Eigen::Triplet<double>> trip;
    for (size_t i = 0; i < n; ++i)
      if (dof[i] >= 0) R.segment<3>(3 * dof[i]) += load[i];
    auto block = [&](int r, int c, const Eigen::Matrix3d& J) {
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) trip.emplace_back(3 * r + a, 3 * c + b, J(a, b));
    };
    for (const soak::Spring& s : springs) {
      const double k = spring_k(p, s.kind);
      if (k <= 0) continue;
      const Vec d = x[s.b] - x[s.a];
      const double l = d.norm();
      const Vec e = d / l;
      const Vec fa = k * (l - s.rest) * e;  // on a, towards b; fb = -fa
      const Eigen::Matrix3d J =
          k * ((1 - s.rest / l) * (Eigen::Matrix3d::Identity() - e * e.transpose()) + e * e.transpose());
      const int a = dof[s.a], b = dof[s.b];  // dfa/dxb = J, dfa/dxa = -J
      if (a >= 0) R.segment<3>(3 * a) += fa, block(a, a, -J);
      if (b >= 0) R.segment<3>(3 * b) -= fa, block(b, b, -J);
      if (a >= 0 && b >= 0) block(a, b, J), block(b, a, J);
    }
    out.residual = 0;
    for (int i = 0; i < nd; ++i) out.residual = std::max(out.residual, R.segment<3>(3 * i).norm());
    out.iterations = it;
    if (out.residual < 1e-11 || it == 49) break;  // the residual reported is of the x returned
    Eigen::SparseMatrix<double> K(3 * nd, 3 * nd);
    K.setFromTriplets(trip.begin(), trip.end());
    Eigen::SparseLU<Eigen::SparseMatrix<double>> lu(K);
    if (lu.info() != Eigen::Success) {
      out.residual = INFINITY;  // a singular Jacobian: no answer (callers check the residual)
      break;
    }
    const Eigen::VectorXd dx = lu.solve(-R);
    for (size_t i = 0; i < n; ++i)
      if (dof[i] >= 0) x[i] += dx.segment<3>(3 * dof[i]);
  }
  out.x = std::move(x);
  return out;
}

}  // namespace soak_test
