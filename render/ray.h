// SPDX-License-Identifier: Apache-2.0
/// @file render/ray.h
/// @brief A ray and a ray segment (span), in whichever space the name says.
#pragma once

#include <Eigen/Core>
#include <limits>

namespace curvflow::render {

constexpr double kInfinity = std::numeric_limits<double>::infinity();

/// @brief origin + t dir for t in [tMin, tMax]. Camera rays are in world space with a unit
/// direction, so t is a world distance.
struct Ray {
    Eigen::Vector3d origin = Eigen::Vector3d::Zero();
    Eigen::Vector3d dir = Eigen::Vector3d(0.0, 0.0, -1.0);
    double tMin = 0.0, tMax = kInfinity;
    Eigen::Vector3d at(double t) const { return origin + t * dir; }
};

/// @brief A segment [t0, t1] of a ray's parameter.
struct Span {
    double t0 = 0.0, t1 = 0.0;
    double length() const { return t1 - t0; }
};

}  // namespace curvflow::render
