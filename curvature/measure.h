// SPDX-License-Identifier: Apache-2.0
/// @file curvature/measure.h
/// @brief What can be measured at a probe point (DESIGN.md, paper Sec. 3, 5.1, 7), the ONE table
/// of measure names (command lines, CSV headers, transfer-function files, EXR AOVs), query sets
/// closed over their prerequisites, and evaluate(): a Sample -> the asked measures.
///
/// Only what is asked is computed: a MeasureSet remembers what was asked and closes over what
/// that needs (k1 needs the geometry tensor, which needs the normal and the Hessian, ...).
/// evaluate() never allocates, throws or returns NaN: where |g| is below the threshold every
/// curvature measure is 0 and kSmallGradient is set in the flags.
#pragma once

#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "curvature/geometry.h"
#include "curvature/probe.h"

namespace curvflow::curvature {

/// @brief Every measure. Keep in the order of the table in measure.cc.
enum class Measure : std::uint8_t {
    Value,           ///< "value": f
    Gradient,        ///< "gradient": g (vector)
    GradMag,         ///< "gradmag": |g|
    Normal,          ///< "normal": n = s g/|g| (vector, outward)
    Hessian,         ///< "hessian": H (symmetric: xx,xy,xz,yy,yz,zz)
    GeometryTensor,  ///< "geomtensor": G = s P H P/|g| (symmetric)
    K1,              ///< "k1": larger principal curvature
    K2,              ///< "k2": smaller principal curvature
    Mean,            ///< "mean": (k1 + k2)/2
    Gauss,           ///< "gauss": k1 k2
    Total,           ///< "total": sqrt(k1^2 + k2^2) = |G|_F
    Flowline,        ///< "flowline": |P H n|/|g| (Sec. 7)
    View,            ///< "kv": v^T G v/(v^T P v) along the view direction (Sec. 5.1)
    NdotV,           ///< "ndotv": n . v/|v| (contour tables, Eq. 5)
    Dir1,            ///< "dir1": principal direction of k1 (vector, unit, sign arbitrary)
    Dir2,            ///< "dir2": principal direction of k2 (vector)
    ShapeIndex,      ///< "shapeindex": (2/pi) atan((k1+k2)/(k1-k2)), in [-1, 1]
    Curvedness,      ///< "curvedness": sqrt((k1^2+k2^2)/2)
};
inline constexpr int kMeasureCount = 18;

/// @brief Number of doubles a measure fills: 1 scalar, 3 vector, 6 symmetric matrix.
int componentCount(Measure m);
/// @brief Offset of a measure's first component in MeasureValues::v.
int componentOffset(Measure m);
/// @brief Total components of all measures (size of MeasureValues::v).
inline constexpr int kMeasureComponents = 36;

/// @brief The measure's name on command lines, CSV headers, transfer files and AOVs.
std::string_view name(Measure m);
/// @brief Column names of a measure: "k1"; "gradient_x","gradient_y","gradient_z";
/// "hessian_xx","hessian_xy","hessian_xz","hessian_yy","hessian_yz","hessian_zz".
std::vector<std::string> columnNames(Measure m);
/// @brief Parse a name or one of its aliases ("gaussian", "meancurv", "view", "si", ...).
std::optional<Measure> measureFromName(std::string_view s);
/// @brief Parse or throw ConfigError listing the known names.
Measure parseMeasure(std::string_view s);
/// @brief Every measure name, in table order (for --help and error messages).
std::vector<std::string> measureNames();
/// @brief The derivative order a measure needs by itself (value: Value; normal: Gradient; ...).
Need need(Measure m);
/// @brief True when a measure needs a view direction (kv, ndotv).
bool needsView(Measure m);

/// @brief A query: the measures asked for, closed over their prerequisites.
class MeasureSet {
public:
    MeasureSet() = default;
    /// @brief Ask for m (and, implicitly, everything it needs).
    MeasureSet& add(Measure m);
    /// @brief Parse "k1,k2,mean" (names or aliases, comma separated). @throw ConfigError
    static MeasureSet parse(std::string_view list);
    /// @brief m was asked for, or is needed by something asked for.
    bool contains(Measure m) const { return (mClosed >> static_cast<int>(m)) & 1u; }
    /// @brief m was asked for explicitly.
    bool asked(Measure m) const { return (mAsked >> static_cast<int>(m)) & 1u; }
    /// @brief The asked measures in the order they were added.
    const std::vector<Measure>& askedList() const { return mOrder; }
    /// @brief Highest derivative order the closed set needs.
    Need maxNeed() const { return mNeed; }
    bool needsView() const;
    bool empty() const { return mAsked == 0; }
    std::uint32_t closedBits() const { return mClosed; }

private:
    std::uint32_t mAsked = 0, mClosed = 0;
    Need mNeed = Need::Value;
    std::vector<Measure> mOrder;
};

/// @brief Values of every measure, at fixed offsets (componentOffset). Measures not in the set
/// stay 0. Plain data: no allocation.
struct MeasureValues {
    /// All components 0 (the value of every measure not computed). Zeroed with Eigen's
    /// unrolled vector stores: a plain `v{}` becomes a `rep stos`, whose start-up latency is
    /// long next to the arithmetic of one probe.
    MeasureValues() {
        Eigen::Map<Eigen::Matrix<double, kMeasureComponents, 1>>(v.data()).setZero();
    }
    std::array<double, kMeasureComponents> v;
    std::uint32_t flags = kProbeOk;  ///< the probe's flags | kSmallGradient when |g| <= threshold
    double operator[](Measure m) const { return v[componentOffset(m)]; }
    double& operator[](Measure m) { return v[componentOffset(m)]; }
    const double* components(Measure m) const { return v.data() + componentOffset(m); }
    Eigen::Vector3d vec(Measure m) const {
        const double* p = components(m);
        return {p[0], p[1], p[2]};
    }
};

/// @brief Options of evaluate().
struct EvaluateOptions {
    double gradientThreshold = 1e-9;  ///< |g| (world) at or below this: curvature undefined
};

/// @brief Compute the measures of `set` from a probe sample (world space). Never throws, never
/// NaN. @param view the view direction (any length; used by kv and ndotv only)
MeasureValues evaluate(const Sample& sample, const MeasureSet& set, Inside inside,
                       const Eigen::Vector3d& view = Eigen::Vector3d(0, 0, 1),
                       const EvaluateOptions& options = {});

/// @brief evaluate() of `count` samples into packed table rows: row l (rows[l]) gets the
/// asked measures' components (askedList order), then the flags as a double, as
/// measureTable writes them. The values are evaluate()'s, bit for bit. With count = 4 and a
/// set asking curvature (and not kv, ndotv, the principal directions or the shape index),
/// the four samples' arithmetic runs side by side (AVX2 vectors where the CPU has them).
void evaluateRows(const Sample* samples, int count, const MeasureSet& set, Inside inside,
                  const Eigen::Vector3d& view, const EvaluateOptions& options,
                  double* const* rows);
/// @brief evaluateRows of the block's lanes (block.count rows), bit for bit the same.
void evaluateBlock(const SampleBlock& block, const MeasureSet& set, Inside inside,
                   const Eigen::Vector3d& view, const EvaluateOptions& options,
                   double* const* rows);

/// @brief Probe and evaluate at many world points, in parallel (TBB; one probe per task), the
/// results in the order of the points. Gradient threshold of options applies to probe and
/// evaluate alike. @throw ConfigError as Probe's constructor
std::vector<MeasureValues> measureAtPoints(const openvdb::FloatGrid& grid, const FilterSet& filters,
                                           const MeasureSet& set, Inside inside,
                                           const std::vector<Eigen::Vector3d>& pointsWorld,
                                           const Eigen::Vector3d& view = Eigen::Vector3d(0, 0, 1),
                                           const EvaluateOptions& options = {});

/// @brief Parse "lower" / "higher". @throw ConfigError
Inside parseInside(std::string_view s);
std::string_view name(Inside inside);

}  // namespace curvflow::curvature
