// Double-precision SPH kernel shared by the CPU references of the tests:
// the cubic spline of cl/common.h (Monaghan 1992 in the q = r/h form of
// Koschier et al. 2019, eq. 4), support radius h.
#pragma once

#include "stages/boundary.hpp"

#include <Eigen/Dense>

#include <cmath>

namespace soak_test {

using Vec = Eigen::Vector3d;

inline double w(double r, double h) {
  const double q = r / h, s = 8.0 / (M_PI * h * h * h);
  return q <= 0.5 ? s * (6 * q * q * (q - 1) + 1) : q < 1 ? 2 * s * std::pow(1 - q, 3) : 0.0;
}
inline double dwdr(double r, double h) {
  const double q = r / h, s = 8.0 / (M_PI * h * h * h);
  return q <= 0.5 ? s * (18 * q * q - 12 * q) / h : -6 * s * (1 - q) * (1 - q) / h;
}
inline Vec grad_w(const Vec& d, double h) {  // d = x_i - x_j
  const double r = d.norm();
  if (r >= h || r <= 1e-9 * h) return Vec::Zero();
  return d * (dwdr(r, h) / r);
}
inline Vec vec(const soak::Point& p) { return Vec(p[0], p[1], p[2]); }

}  // namespace soak_test
