// SPDX-License-Identifier: Apache-2.0
#include "curvature/geometry.h"

#include <Eigen/Eigenvalues>
#include <cmath>

namespace curvflow::curvature {

double Curvature::total() const { return std::sqrt(k1 * k1 + k2 * k2); }

double Curvature::shapeIndex() const {
    // Koenderink: S = (2/pi) atan((k1 + k2)/(k1 - k2)); umbilics (k1 == k2) give +-1, flat 0.
    const double sum = k1 + k2, diff = k1 - k2;
    if (diff == 0.0) return sum > 0.0 ? 1.0 : (sum < 0.0 ? -1.0 : 0.0);
    return (2.0 / M_PI) * std::atan(sum / diff);
}

double Curvature::curvedness() const { return std::sqrt(0.5 * (k1 * k1 + k2 * k2)); }

Curvature curvatureFromDerivatives(const Eigen::Vector3d& g, const Eigen::Matrix3d& H,
                                   Inside inside, const CurvatureOptions& options) {
    Curvature c;
    c.gradMag = g.norm();
    if (!(c.gradMag > options.gradientThreshold) || !H.allFinite()) return c;
    const double s = static_cast<double>(static_cast<int>(inside));
    c.normal = s * g / c.gradMag;                                     // n = s g/|g|
    const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - c.normal * c.normal.transpose();
    c.geometryTensor = (s / c.gradMag) * (P * H * P);                 // G = s P H P / |g|
    const double T = c.geometryTensor.trace();
    const double F2 = c.geometryTensor.squaredNorm();                 // |G|_F^2
    const double root = std::sqrt(std::max(0.0, 2.0 * F2 - T * T));
    c.k1 = 0.5 * (T + root);
    c.k2 = 0.5 * (T - root);
    if (options.flowline) {
        c.kFlow = (P * (H * c.normal)).norm() / c.gradMag;            // Sec. 7
    }
    c.valid = true;
    return c;
}

double viewCurvature(const Curvature& c, const Eigen::Vector3d& view) {
    // Sec. 5.1: kv = v^T G v / (v^T P v), v^T P v = |v|^2 - (v.n)^2
    const double denom = view.squaredNorm() - std::pow(view.dot(c.normal), 2);
    if (!c.valid || !(denom > 1e-12 * view.squaredNorm())) return 0.0;
    return view.dot(c.geometryTensor * view) / denom;
}

void principalDirections(const Curvature& c, Eigen::Vector3d& dir1, Eigen::Vector3d& dir2) {
    if (!c.valid) {
        dir1.setZero();
        dir2.setZero();
        return;
    }
    // G has eigenvalues k1, k2 and 0 (eigenvector n). Add a large multiple of n n^T so the
    // normal's eigenvalue sorts below both curvatures, then take the top two.
    const double shift = std::abs(c.k1) + std::abs(c.k2) + 1.0;
    const Eigen::Matrix3d M = c.geometryTensor - shift * c.normal * c.normal.transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(M);  // ascending eigenvalues
    dir1 = eig.eigenvectors().col(2);
    dir2 = eig.eigenvectors().col(1);
}

}  // namespace curvflow::curvature
