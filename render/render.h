// SPDX-License-Identifier: Apache-2.0
/// @file render/render.h
/// @brief The curvature raycaster (paper Sec. 5-7): one frame of an openvdb::FloatGrid.
///
/// Rays visit only the active part of the tree: the grid's topology dilated by the filter
/// radius (a box, so every skipped sample's kernel footprint is inactive) is marched with
/// OpenVDB's hierarchical DDA at leaf granularity; samples lie on the lattice t = k * step
/// along each ray, so skipping changes no sample.
/// - Surface mode: find the first sign change of f - iso along the lattice, refine it by
///   safeguarded secant/bisection to refineVoxels, probe (with Hessian) and shade once.
///   Exact and fast for level sets.
/// - Volume mode: post-classification front-to-back compositing, opacity corrected for the
///   step, early termination at opacityCutoff. Samples whose kernel footprint leaves the
///   active voxels are transparent (they would see background, not data: dense volume faces).
/// Colour = shading g(n.l) * transfer colour; AOVs are the hit's measures (surface) or the
/// opacity-weighted average of the composited samples (volume).
/// Images are a pure function of (grid, settings): tiles run on TBB and the result is
/// bit-identical for any thread count.
#pragma once

#include <openvdb/openvdb.h>

#include <Eigen/Core>

#include <cstdint>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "curvature/kernel.h"
#include "curvature/measure.h"
#include "curvature/util/progress.h"
#include "render/camera.h"
#include "render/image.h"
#include "render/transfer.h"

namespace curvflow::render {

enum class Mode { Surface, Volume };
/// @brief "surface" / "volume". @throw ConfigError
Mode parseMode(std::string_view s);
std::string_view name(Mode m);

enum class Shading {
    None,   ///< g = 1
    Gooch,  ///< cool-to-warm tone in n.l (Gooch et al. 1998), multiplied with the colour
    Phong,  ///< ambient + diffuse max(0, n.l) + white specular (Blinn-Phong)
};
/// @brief "none" / "gooch" / "phong". @throw ConfigError
Shading parseShading(std::string_view s);
std::string_view name(Shading s);

/// @brief Everything that defines a frame. Defaults suit a narrow-band level set.
struct RenderSettings {
    Camera camera;
    Mode mode = Mode::Surface;
    double iso = 0.0;  ///< the isovalue (surface mode)
    curvature::FilterSet filters = curvature::FilterSet::fromSpec("bspline3");
    curvature::Inside inside = curvature::Inside::Lower;  ///< Lower: SDFs; Higher: CT
    TransferFunction transfer;  ///< empty: white surface
    Shading shading = Shading::Gooch;
    /// @brief Direction towards the light, camera space (x right, y up, +z towards the eye).
    Eigen::Vector3d lightCamera = Eigen::Vector3d(-0.35, 0.5, 1.0);
    /// @brief Extra float channels: "depth" (world distance along the ray) and any measure
    /// name of curvature/measure.h (vectors give _x/_y/_z channels, via columnNames()).
    std::vector<std::string> aovs;
    double stepVoxels = 0.5;      ///< sample spacing, in units of the smallest voxel edge
    double refineVoxels = 1e-3;   ///< surface mode: crossing bracketed to this many voxels
    double refStepVoxels = 1.0;   ///< transfer-function opacities are per this length
    double opacityCutoff = 0.99;  ///< volume mode: stop when accumulated opacity reaches it
    double gradientThreshold = 1e-9;  ///< |g| (world) below which curvature is undefined
    int tileSize = 16;            ///< pixels per tile edge (the unit of parallel work)
    int threads = 0;              ///< 0: all cores; 1: serial; N: at most N threads
    bool skipEmpty = true;        ///< false: march the whole grid bounding box (tests)
    /// @brief Surface mode on a GRID_LEVEL_SET grid (values are world distances): advance
    /// max(1, floor(0.8 |f - iso| / step)) lattice steps at a time (sphere tracing on the
    /// sample lattice). Other grids always take single steps.
    bool distanceStepping = true;
    /// @brief Volume mode: skip, without probing, every sample whose lattice cell provably
    /// has zero opacity (the footprint's value range, widened by the value kernel's absolute
    /// weight sum, lies where an opacity table over Value is 0; Probe::cellValueBounds). Exact:
    /// the image is the same with it off (tests); only the counters differ.
    bool skipTransparentCells = true;
    /// @brief Surface mode on a level set (no active tiles, a partition-of-unity value
    /// kernel): a lattice sample whose whole footprint is inactive reads its sign from one
    /// voxel (the background value there) instead of a probe; the crossing's bracket is
    /// probed as usual. Same crossings (tests); false for comparisons.
    bool skipInactiveCells = true;
};

/// @brief Counters of one render (sums over all rays; integers are exact).
struct RenderStats {
    double seconds = 0.0;
    std::uint64_t rays = 0;           ///< rays that entered the grid's dilated bounding box
    std::uint64_t hits = 0;           ///< surface: rays that hit; volume: rays with alpha > 0
    std::uint64_t samples = 0;        ///< lattice samples probed while marching
    std::uint64_t refineProbes = 0;   ///< value probes spent refining crossings
    std::uint64_t shadeProbes = 0;    ///< full (Hessian) probes used for shading / AOVs
    std::uint64_t earlyTerminations = 0;  ///< volume: rays stopped at opacityCutoff
    std::uint64_t outsideBand = 0;    ///< samples whose footprint left the active voxels
    std::uint64_t transparentCells = 0;  ///< volume: samples skipped by skipTransparentCells
    std::uint64_t inactiveCells = 0;  ///< surface: samples answered by skipInactiveCells
    double lengthMarchedWorld = 0.0;  ///< ray length inside active spans
    double lengthSkippedWorld = 0.0;  ///< ray length inside the bounding box but skipped
    int threads = 1;                  ///< threads used
    double samplesPerSecond() const { return seconds > 0 ? samples / seconds : 0.0; }
};

/// @brief Render one frame: channels R, G, B, A (premultiplied, linear) then settings.aovs.
/// @throw ConfigError for unusable settings (unknown AOV, step <= 0, a filter set the probe
/// cannot hold, an empty grid ...)
Image render(const openvdb::FloatGrid& grid, const RenderSettings& settings,
             RenderStats* stats = nullptr, Progress* progress = nullptr);

/// @brief One record of a pixel's trace (`--pixel X,Y`).
struct TraceSample {
    enum class Kind { Span, March, Refine, Hit, Composite };
    Kind kind = Kind::March;
    double t = 0.0;                    ///< world distance along the ray (Span: t0)
    double t1 = 0.0;                   ///< Span: t1
    Eigen::Vector3d xWorld = Eigen::Vector3d::Zero();
    double value = 0.0;
    std::uint32_t flags = 0;
    Eigen::Vector4d rgba = Eigen::Vector4d::Zero();   ///< Hit / Composite: this sample's colour
    double accumulatedAlpha = 0.0;
    std::vector<std::pair<std::string, double>> measures;  ///< Hit / Composite: measures
};

/// @brief The per-sample trace of pixel (x, y), rendered alone with the same code path.
/// @param[out] pixel when non-null, the pixel's channel values (same order as render())
/// @throw ConfigError as render(), or when (x, y) is outside the image
std::vector<TraceSample> tracePixel(const openvdb::FloatGrid& grid, const RenderSettings& settings,
                                    int x, int y, std::vector<float>* pixel = nullptr);
/// @brief A trace as readable text lines.
std::string formatTrace(const std::vector<TraceSample>& trace);

/// @brief Metadata describing a frame: camera, mode, iso, filters, inside, shading,
/// transfer function (JSON), step, grid name and stats when given.
ImageMetadata renderMetadata(const openvdb::FloatGrid& grid, const RenderSettings& settings,
                             const RenderStats* stats = nullptr);

/// @brief Robust range of a measure over what the camera sees: its 2nd and 98th percentiles
/// over the covered pixels of a small preview render (the settings' mode, camera resized to
/// about `previewPixels` across). For automatic colormap ranges. (0, 0) when nothing is hit.
/// @throw ConfigError as render()
std::pair<double, double> visibleRange(const openvdb::FloatGrid& grid,
                                       const RenderSettings& settings, curvature::Measure m,
                                       int previewPixels = 96);

/// @brief The AOV channel names a list expands to ("normal" -> normal_x, normal_y, normal_z).
/// @throw ConfigError for an unknown name
std::vector<std::string> aovChannelNames(const std::vector<std::string>& aovs);

}  // namespace curvflow::render
