// SPDX-License-Identifier: Apache-2.0
/// @file curvature/probe.h
/// @brief Continuous value, gradient and Hessian of an openvdb::FloatGrid at any world point,
/// by separable convolution with a FilterSet (paper Sec. 4).
///
/// Per probe: S weights per axis per derivative order at the fractional offset, then the S^3
/// neighbourhood is contracted x -> y -> z. Derivatives are taken in index space and mapped to
/// world space with the chain rule on the (affine) index-from-world Jacobian, so anisotropic,
/// rotated and sheared voxels are handled exactly:
///   g_w = J^T g_i,  H_w = J^T H_i J,  J = d(index)/d(world).
/// No allocation, exception or virtual call per probe.
#pragma once

#include <openvdb/openvdb.h>

#include <Eigen/Core>
#include <cstdint>
#include <variant>

#include "curvature/kernel.h"

namespace curvflow::curvature {

/// @brief Which derivatives a probe must compute (each implies the ones before it).
enum class Need : std::uint8_t { Value = 0, Gradient = 1, Hessian = 2 };

/// @brief Probe result flags (bitwise OR).
enum ProbeFlag : std::uint32_t {
    kProbeOk = 0,
    kOutsideBand = 1u << 0,    ///< some voxel of the footprint is inactive (narrow-band edge)
    kSmallGradient = 1u << 1,  ///< |g| below the threshold: normal and curvature undefined
};

/// @brief A measurement, all in world space.
struct Sample {
    double value = 0.0;
    Eigen::Vector3d gradient = Eigen::Vector3d::Zero();
    Eigen::Matrix3d hessian = Eigen::Matrix3d::Zero();
    std::uint32_t flags = kProbeOk;
};

/// @brief Probe of fixed support S (template so every loop has a fixed length).
/// @note Not thread-safe: one per thread (it owns a ValueAccessor and an S^3 cache).
template <int S>
class ProbeT {
public:
    /// @throw ConfigError when the filter set's support exceeds S, or the transform is not affine
    ProbeT(const openvdb::FloatGrid& grid, const FilterSet& filters);

    /// @brief Measure at an index-space point. Never throws; flags report problems.
    Sample atIndex(const Eigen::Vector3d& xIndex, Need need);
    /// @brief Measure at a world-space point (world units).
    Sample atWorld(const Eigen::Vector3d& xWorld, Need need);

    static constexpr int support() { return S; }
    static constexpr int radius() { return S / 2; }
    const openvdb::FloatGrid& grid() const;
    /// @brief |g| (world) below this sets kSmallGradient. Default 1e-9 relative units.
    void setGradientThreshold(double t);

private:
    struct Impl;
    // Implementation detail owned by curvature/probe.cc; see there.
    const openvdb::FloatGrid* mGrid = nullptr;
    FilterSet mFilters;
    openvdb::FloatGrid::ConstAccessor mAccessor;
    Eigen::Matrix3d mIndexFromWorldJ;  // d(index)/d(world)
    Eigen::Matrix4d mIndexFromWorld;
    double mGradientThreshold = 1e-9;
    bool mTrackActive = true;          // report kOutsideBand for inactive footprint voxels
    openvdb::Coord mCachedCell{std::numeric_limits<int>::max()};
    float mCube[S * S * S];
    bool mCubeAllActive = true;
};

extern template class ProbeT<2>;
extern template class ProbeT<4>;
extern template class ProbeT<6>;
extern template class ProbeT<8>;

/// @brief Support chosen at runtime from the filter set: dispatch once per tile or leaf range,
/// then loop on the concrete ProbeT<S>.
class Probe {
public:
    Probe(const openvdb::FloatGrid& grid, const FilterSet& filters);  ///< @throw ConfigError
    /// @brief Call f(ProbeT<S>&) for the concrete probe.
    template <class F>
    decltype(auto) visit(F&& f) {
        return std::visit([&](auto& p) -> decltype(auto) { return f(p); }, mProbe);
    }
    int support() const;
    int radius() const { return support() / 2; }

private:
    std::variant<ProbeT<2>, ProbeT<4>, ProbeT<6>, ProbeT<8>> mProbe;
};

}  // namespace curvflow::curvature
