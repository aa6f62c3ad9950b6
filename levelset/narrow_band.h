// SPDX-License-Identifier: Apache-2.0
/// @file levelset/narrow_band.h
/// @brief Narrow-band maintenance: keep phi a signed distance on a band of a given half-width,
/// by OpenVDB's LevelSetTracker (its HJWENO5 upwind Eikonal scheme; we do not re-derive it),
/// and the checks that the band is wide enough for the stencils in use.
#pragma once

#include <openvdb/openvdb.h>

#include <cstddef>
#include <string>

#include "curvature/util/big_buffer.h"

namespace curvflow::levelset {

/// @brief The upwind gradient of the tracker's Eikonal renormalisation (OpenVDB's
/// BiasedGradientScheme; we do not re-derive it). `Hjweno5` (default): fifth-order HJ-WENO.
/// `Second`: second-order ENO, much cheaper per call (a 3-point instead of a 6-point upwind
/// stencil per axis) and more dissipative at the grid scale, which for "iso" removes more of
/// what the flow leaves (docs/benchmarks.md).
/// `First`: first-order upwind, cheapest, and it moves a clean sphere (a baseline).
enum class RenormScheme { Hjweno5, Second, First };

/// @brief "hjweno5", "second", "first".
const char* renormSchemeName(RenormScheme scheme);
/// @throw ConfigError for any other name
RenormScheme parseRenormScheme(const std::string& name);

/// @brief Stencil radius (voxels) of LevelSetTracker's HJWENO5 renormalisation: the widest
/// stencil every evolver uses.
inline constexpr int kTrackerStencilRadius = 3;

/// @brief Band half-width of a level set in voxels: background / voxel size, rounded.
int bandHalfWidthVoxels(const openvdb::FloatGrid& phi);

/// @brief Half-width a method needs: interface voxels (|phi| < dx) must see their whole
/// stencil of radius `reachVoxels` inside the band, and the tracker needs its own radius.
/// @return max(kTrackerStencilRadius, 1 + reachVoxels)
int requiredHalfWidthVoxels(int reachVoxels);

/// @throw ConfigError "band half-width W < required R [hint: ...]" when the band is narrower
/// than `requiredVoxels`.
void requireBand(const openvdb::FloatGrid& phi, int requiredVoxels);

/// @brief Widen or narrow the band to `halfWidthVoxels` (LevelSetTracker::resize, which
/// renormalises the new layers). @throw ConfigError when phi is not a float level set
void resizeBand(openvdb::FloatGrid& phi, int halfWidthVoxels, bool threaded = true);

/// @brief Scratch of renormalizeInPlace() that a caller renormalising every few steps keeps,
/// so that the band-sized array of new values is not faulted in again each time.
struct RenormScratch {
    BigVector<float> values;       ///< new values of the active voxels, in leaf order
    BigVector<std::size_t> first;  ///< index of each leaf's first active voxel; then the count
};

/// @brief Renormalise phi to a signed distance on the band it has, keeping its topology: the
/// same Eikonal iterations as LevelSetTracker::normalize (TVD_RK1, OpenVDB's own upwind
/// gradient math::ISGradientNormSqrd on the same 19 values, the tracker's update expression),
/// without the dilation and the trim of renormalize(), then clamp values to +-background.
/// The values come out bit for bit those of renormalizeInPlaceByTracker() (tested); what
/// differs is how the stencil is read: from a padded copy of each leaf and its face
/// neighbours instead of through tree accessors, and eight voxels of a row at a time (one
/// kernel over curvature/util/lanes.h, in the instruction set simd::active() names; the same
/// bits either way). Faster (docs/benchmarks.md). Valid while the interface is well inside
/// the band. Every active voxel keeps its leaf, offset and leaf-buffer address.
void renormalizeInPlace(openvdb::FloatGrid& phi, int iterations, bool threaded = true,
                        RenormScheme scheme = RenormScheme::Hjweno5,
                        RenormScratch* scratch = nullptr);

/// @brief Renormalise phi to a signed distance and rebuild the band around the moved
/// interface: LevelSetTracker::track's three steps (dilate the active voxels by one face
/// layer, `iterations` Eikonal iterations, trim the voxels at or beyond +-background and
/// prune), with the iterations done by renormalizeInPlace(). The values and the topology come
/// out bit for bit those of renormalizeByTracker() (tested), much faster (docs/benchmarks.md).
void renormalize(openvdb::FloatGrid& phi, int iterations, bool threaded = true,
                 RenormScheme scheme = RenormScheme::Hjweno5, RenormScratch* scratch = nullptr);

/// @brief The same by LevelSetTracker::track itself: the reference renormalize() is tested
/// against.
void renormalizeByTracker(openvdb::FloatGrid& phi, int iterations, bool threaded = true,
                          RenormScheme scheme = RenormScheme::Hjweno5);

/// @brief The same by LevelSetTracker::normalize itself (which reallocates the leaf buffers),
/// then the clamp: the reference renormalizeInPlace() is tested against.
void renormalizeInPlaceByTracker(openvdb::FloatGrid& phi, int iterations, bool threaded = true,
                                 RenormScheme scheme = RenormScheme::Hjweno5);

/// @brief true when every active value and the background are finite.
bool allFinite(const openvdb::FloatGrid& phi);

/// @brief The band's edge nearest the interface: min |phi| (world units) over the active
/// voxels that have an inactive face neighbour; +infinity when there is none. From the leaves'
/// value masks, 64 voxels per word (an active tile counts as active voxels), so it costs a
/// small fraction of a pass over the band's values.
float nearestEdgeDistance(const openvdb::FloatGrid& phi, bool threaded = true);

}  // namespace curvflow::levelset
