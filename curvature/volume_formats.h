// SPDX-License-Identifier: Apache-2.0
/// @file curvature/volume_formats.h
/// @brief Scanner volume formats besides NRRD: NIfTI-1 (`.nii`, `.nii.gz`) and Inrimage
/// (`.inr`, `.inr.gz`). Both become a dense openvdb::FloatGrid exactly as readNrrd does
/// (volume_io.h: sample (i, j, k) is voxel Coord(i, j, k), all active, background = mean of
/// the boundary voxels, fog class, the file's affine index-to-world map).
///
/// NIfTI-1 (https://nifti.nimh.nih.gov/nifti-1): single-file `n+1` images, either byte order;
/// datatypes uint8, int8, int16, uint16, int32, uint32, float32, float64; values scaled by
/// scl_slope/scl_inter when the slope is non-zero; the map from the sform when sform_code > 0,
/// else the qform quaternion (with qfac = pixdim[0]) when qform_code > 0, else pixdim. World
/// coordinates are the file's (RAS+ for scanner data), not flipped.
///
/// Inrimage 4: a text header `#INRIMAGE-4#{` ... `##}` padded to a multiple of 256 bytes
/// (XDIM YDIM ZDIM VDIM TYPE PIXSIZE SCALE CPU VX VY VZ), then raw data, x fastest. TYPE
/// `unsigned fixed` / `signed fixed` (8, 16, 32, 64 bits) or `float` (32, 64 bits); CPU
/// decm/alpha/pc (little endian) or sun/sgi/mips (big endian); VX VY VZ the voxel size (the
/// origin is 0); SCALE must be 2**0. VDIM must be 1 (one scalar per voxel).
///
/// Every inconsistency is an IoError naming the file: a size that disagrees with the data,
/// an unsupported type, more than one component, an absurd size (refused before anything is
/// allocated: at most 2^31 voxels, data read in chunks so a lying header costs nothing),
/// corrupt gzip, NaN/Inf values.
#pragma once

#include <openvdb/openvdb.h>

#include <Eigen/Core>

#include <filesystem>
#include <string>

namespace curvflow::curvature {

/// @brief A volume read from a NIfTI or INR file.
struct ScannerVolume {
    openvdb::FloatGrid::Ptr grid;
    std::size_t sizes[3] = {0, 0, 0};
    Eigen::Matrix3d worldFromIndexLinear = Eigen::Matrix3d::Identity();  ///< columns: axis steps
    Eigen::Vector3d worldOrigin = Eigen::Vector3d::Zero();             ///< world of index (0,0,0)
    double minValue = 0.0, maxValue = 0.0;
    std::string type;  ///< the stored type, e.g. "int16", "float32"
};

/// @brief Read a NIfTI-1 `.nii` or `.nii.gz`. @throw IoError naming the file and the problem
ScannerVolume readNiftiVolume(const std::filesystem::path& path);
/// @brief Read an Inrimage `.inr` or `.inr.gz`. @throw IoError
ScannerVolume readInrVolume(const std::filesystem::path& path);

/// @brief True for names ending in .nii, .nii.gz, .inr or .inr.gz (any case).
bool isNiftiPath(const std::filesystem::path& path);
bool isInrPath(const std::filesystem::path& path);

}  // namespace curvflow::curvature
