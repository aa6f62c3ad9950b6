// SPDX-License-Identifier: Apache-2.0
/// @file levelset/narrow_band.h
/// @brief Narrow-band maintenance: keep phi a signed distance on a band of a given half-width,
/// by OpenVDB's LevelSetTracker (its HJWENO5 upwind Eikonal scheme; we do not re-derive it),
/// and the checks that the band is wide enough for the stencils in use.
#pragma once

#include <openvdb/openvdb.h>

#include <string>

namespace curvflow::levelset {

/// @brief The upwind gradient of the tracker's Eikonal renormalisation (OpenVDB's
/// BiasedGradientScheme; we do not re-derive it). `Hjweno5` (default): fifth-order HJ-WENO.
/// `Second`: second-order ENO, about 3x cheaper per call and more dissipative at the grid
/// scale, which for "iso" removes more of what the flow leaves (docs/benchmarks.md).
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

/// @brief Renormalise phi to a signed distance and rebuild the band around the moved
/// interface (LevelSetTracker::track: dilate one layer, `iterations` Eikonal iterations,
/// trim voxels beyond the half-width).
void renormalize(openvdb::FloatGrid& phi, int iterations, bool threaded = true,
                 RenormScheme scheme = RenormScheme::Hjweno5);

/// @brief Renormalise phi to a signed distance on the band it has, keeping its topology
/// (LevelSetTracker::normalize, the same Eikonal iterations as renormalize() without the
/// dilation and the trim), then clamp values to +-background. Valid while the interface is
/// well inside the band; about 2.3x cheaper than renormalize() (docs/benchmarks.md). Every
/// active voxel keeps its leaf and offset, but the leaf buffers are reallocated: addresses
/// into them must be re-read.
void renormalizeInPlace(openvdb::FloatGrid& phi, int iterations, bool threaded = true,
                        RenormScheme scheme = RenormScheme::Hjweno5);

/// @brief true when every active value and the background are finite.
bool allFinite(const openvdb::FloatGrid& phi);

}  // namespace curvflow::levelset
