// SPDX-License-Identifier: Apache-2.0
/// @file experiments/common/inputs.h
/// @brief The one place that turns an input argument into a grid: files (.vdb, .nrrd/.nhdr,
/// meshes .obj/.ply/.off) and procedural scenes ("scene:NAME[,key=value...]").
/// Libraries take grids; only experiments/ maps names and files to them.
#pragma once

#include <openvdb/openvdb.h>

#include <filesystem>
#include <string>

namespace curvflow::experiments {

/// @brief What an input argument resolved to.
struct LoadedInput {
    openvdb::FloatGrid::Ptr grid;
    bool isLevelSet = false;           ///< narrow-band SDF (negative inside) vs a scalar volume
    std::string description;           ///< for manifests: "file x.vdb grid 'surface'", "scene torus ..."
    std::filesystem::path file;        ///< empty for procedural scenes (no checksum)
};

/// @brief Load `input`:
/// - `*.vdb`: the float grid named `gridName` (or the first float grid when empty);
/// - `*.nrrd`, `*.nhdr`: a scalar volume with its affine map;
/// - `*.nii`, `*.nii.gz` (NIfTI-1), `*.inr`, `*.inr.gz` (Inrimage): a scalar volume with its
///   affine map (curvature/volume_formats.h);
/// - `*.obj`, `*.ply`, `*.off`: a mesh, converted to a narrow-band level set with
///   `voxelsAcross` voxels along its longest side;
/// - `scene:NAME[,key=value,...]`: a procedural scene (levelset scenes: sphere, torus, csg, ...;
///   curvature fields: marschner-lobb, quadric patches, ...).
/// @throw IoError / ConfigError with the file and the problem
LoadedInput loadInput(const std::string& input, const std::string& gridName = {},
                      int voxelsAcross = 128);

/// @brief The level set an evolver runs on: a level-set input as it is; a scalar volume's
/// isosurface `iso` (required: ConfigError when NaN) as a signed distance, resampled to cubic
/// voxels of its smallest spacing when the scan's are not (the evolvers need one dx; the head
/// CT's 0.96 x 0.96 x 1.5 mm slices keep their stair-steps). `inside`: "lower" | "higher".
/// @throw ConfigError
openvdb::FloatGrid::Ptr levelSetOf(const LoadedInput& input, double iso, const std::string& inside);

}  // namespace curvflow::experiments
