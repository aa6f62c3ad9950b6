// SPDX-License-Identifier: Apache-2.0
/// @file curvature/geometry.h
/// @brief Curvature from gradient and Hessian (paper Sec. 3, cleaned in DESIGN.md).
///
/// With s = +1 when the inside has LOWER values (SDFs) and s = -1 when it is HIGHER (CT):
///   n = s g/|g|,  P = I - n n^T,  G = s P H P / |g|,  T = tr G,  F = |G|_F,
///   k1,2 = (T +- sqrt(2F^2 - T^2))/2,  kf = |P H n| / |g|,  kv = v^T G v / (v^T P v).
/// A sphere SDF of radius r (s = +1) has k1 = k2 = 1/r: convex is positive.
#pragma once

#include <Eigen/Core>

namespace curvflow::curvature {

/// @brief s in DESIGN.md. SDFs (OpenVDB level sets): Lower. CT scans: Higher (Teem's sign).
enum class Inside : int { Lower = +1, Higher = -1 };

/// @brief Differential geometry of the isosurface through a point.
struct Curvature {
    bool valid = false;                               ///< false where |g| is below threshold
    double gradMag = 0.0;                             ///< |g|, world units
    Eigen::Vector3d normal = Eigen::Vector3d::Zero(); ///< outward, n = s g/|g|
    Eigen::Matrix3d geometryTensor = Eigen::Matrix3d::Zero();  ///< G
    double k1 = 0.0, k2 = 0.0;                        ///< k1 >= k2, 1/world units
    double kFlow = 0.0;                               ///< flowline curvature |P H n| / |g|
    double mean() const { return 0.5 * (k1 + k2); }
    double gauss() const { return k1 * k2; }
    double total() const;                             ///< sqrt(k1^2 + k2^2)
    double shapeIndex() const;                        ///< (2/pi) atan((k1+k2)/(k1-k2)), in [-1,1]
    double curvedness() const;                        ///< sqrt((k1^2+k2^2)/2)
};

/// @brief What to compute beyond k1, k2 (the cheap part); see measure.h for the full query.
struct CurvatureOptions {
    bool flowline = false;
    double gradientThreshold = 1e-9;
};

/// @brief Curvature of the isosurface from world-space g and H. Never NaN: `valid` is false
/// (and every number 0) when |g| <= threshold.
Curvature curvatureFromDerivatives(const Eigen::Vector3d& g, const Eigen::Matrix3d& H,
                                   Inside inside, const CurvatureOptions& options = {});

/// @brief Curvature along a view direction v (Sec. 5.1): v^T G v / (v^T P v); 0 when v is
/// (nearly) parallel to n.
double viewCurvature(const Curvature& c, const Eigen::Vector3d& view);

/// @brief Principal directions (unit, tangent): eigenvectors of G for k1 and k2.
void principalDirections(const Curvature& c, Eigen::Vector3d& dir1, Eigen::Vector3d& dir2);

}  // namespace curvflow::curvature
