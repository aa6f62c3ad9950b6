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
/// - `*.obj`, `*.ply`, `*.off`: a mesh, converted to a narrow-band level set with
///   `voxelsAcross` voxels along its longest side;
/// - `scene:NAME[,key=value,...]`: a procedural scene (levelset scenes: sphere, torus, csg, ...;
///   curvature fields: marschner-lobb, quadric patches, ...).
/// @throw IoError / ConfigError with the file and the problem
LoadedInput loadInput(const std::string& input, const std::string& gridName = {},
                      int voxelsAcross = 128);

}  // namespace curvflow::experiments
