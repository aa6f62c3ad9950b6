// SPDX-License-Identifier: Apache-2.0
/// @file experiments/common/voxel_nrrd.h
/// @brief A level set as a dense NRRD of phi / dx over an index box, and back: the files that
/// `bench smooth` exchanges with `curvflow-itk-smooth` (ITK's fourth-order filters work in
/// voxel units on a dense image with unit spacing and origin 0).
#pragma once

#include <openvdb/openvdb.h>

#include <filesystem>

namespace curvflow::experiments {

/// Voxels of padding around the active voxels in the box ITK sees.
inline constexpr int kItkPadVoxels = 10;

/// @brief The index box ITK sees: the active voxels' box plus kItkPadVoxels on every side.
openvdb::CoordBBox itkBox(const openvdb::FloatGrid& grid);

/// @brief Write phi / dx over `box` as a 3-D NRRD of doubles (sample (i, j, k) = voxel
/// box.min + (i, j, k), no spatial fields). Outside the band: +-background / dx.
/// @throw IoError
void writeVoxelNrrd(const std::filesystem::path& path, const openvdb::FloatGrid& grid,
                    const openvdb::CoordBBox& box);

/// @brief Read such a NRRD (ITK's output) back as a level set on `like`'s transform, world
/// units: the voxels within 4 voxels of the front are set (enough for the zero-crossing
/// measures: |phi| < dx and their 6 neighbours).
/// @throw IoError when the sizes are not `box`'s or a sample is NaN/Inf
openvdb::FloatGrid::Ptr readVoxelNrrd(const std::filesystem::path& path,
                                      const openvdb::FloatGrid& like,
                                      const openvdb::CoordBBox& box);

}  // namespace curvflow::experiments
