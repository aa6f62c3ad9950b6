// SPDX-License-Identifier: Apache-2.0
/// @file curvature/volume_io.h
/// @brief NRRD volumes and arrays (http://teem.sourceforge.net/nrrd/format.html): the format
/// Teem reads, so every comparison with `teem-gprobe` uses the same file.
///
/// Reading: `.nrrd` (attached data) and `.nhdr` + detached data (`data file: NAME`, `data file:
/// LIST`, or the `data file: FORMAT MIN MAX STEP [SUBDIM]` form); encodings raw, gzip and ascii;
/// types (u)char / (u)short / (u)int / (u)longlong / float / double under all their NRRD
/// aliases; `endian`; `line skip` / `byte skip` (raw: -1 = data at the end of the file).
/// The index-to-world map comes from `space directions` + `space origin`, else from
/// `spacings` (+ `axis mins` as origin), else the identity. World coordinates are the file's
/// `space` as written (no RAS/LPS flip).
///
/// A volume becomes a dense openvdb::FloatGrid: NRRD sample (i, j, k) (i fastest) is voxel
/// Coord(i, j, k), every voxel of [0, size) active, the transform is the file's affine map
/// (anisotropic/rotated voxels stay as they are: the probe applies the chain rule).
/// The grid's **background** is the mean of the volume's boundary voxels (the "edge value":
/// air for a CT, the far-field value of an SDF), so values just outside the box are
/// plausible; probes whose footprint leaves the box are flagged kOutsideBand anyway.
/// Values are converted to float (double data loses precision beyond 24 bits).
#pragma once

#include <openvdb/openvdb.h>

#include <Eigen/Core>

#include <array>
#include <cstddef>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

namespace curvflow::curvature {

/// @brief The header fields of a NRRD file that matter here (all others are kept in `fields`).
struct NrrdHeader {
    std::string type;                   ///< canonical: char uchar short ushort int uint
                                        ///< longlong ulonglong float double
    std::vector<std::size_t> sizes;     ///< per axis, axis 0 fastest
    std::string encoding = "raw";       ///< canonical: raw gzip ascii
    std::string endian = "little";      ///< of the data as stored
    std::string space;                  ///< `space` field, may be empty
    int spaceDimension = 0;             ///< 0 when no space is given
    /// `space directions`: one world vector per axis (empty vector for a `none` axis)
    std::vector<std::vector<double>> spaceDirections;
    std::vector<double> spaceOrigin;    ///< `space origin`, may be empty
    std::vector<double> spacings;       ///< `spacings` (NaN for an axis without one)
    std::vector<double> axisMins;       ///< `axis mins`
    std::vector<std::filesystem::path> dataFiles;  ///< detached data, empty when attached
    long lineSkip = 0, byteSkip = 0;
    std::map<std::string, std::string> fields;      ///< every `field: value`, as written
    std::map<std::string, std::string> keyValues;   ///< every `key:=value`
    std::size_t elementCount() const;               ///< product of sizes
};

/// @brief A NRRD array of any dimension, values converted to double.
struct NrrdArray {
    NrrdHeader header;
    std::vector<double> data;  ///< elementCount() values, axis 0 fastest
};

/// @brief A volume read into a grid, with the header it came from.
struct NrrdVolume {
    openvdb::FloatGrid::Ptr grid;
    NrrdHeader header;
    Eigen::Matrix3d worldFromIndexLinear = Eigen::Matrix3d::Identity();  ///< columns: axis steps
    Eigen::Vector3d worldOrigin = Eigen::Vector3d::Zero();             ///< world of index (0,0,0)
    double minValue = 0.0, maxValue = 0.0;
};

/// @brief Read the header of a `.nrrd` or `.nhdr` (data not read). @throw IoError naming the
/// file and the problem
NrrdHeader readNrrdHeader(const std::filesystem::path& path);
/// @brief Read any NRRD array (all dimensions) as doubles. @throw IoError
NrrdArray readNrrdArray(const std::filesystem::path& path);
/// @brief Read a 3D scalar volume (dimension 3, or 4 with a leading axis of size 1) into a
/// dense FloatGrid named after the file stem; see the file comment. @throw IoError
NrrdVolume readNrrdVolume(const std::filesystem::path& path);
/// @brief readNrrdVolume(path).grid. @throw IoError
openvdb::FloatGrid::Ptr readNrrd(const std::filesystem::path& path);

/// @brief The dense FloatGrid of a scalar volume, by the rules above (shared by every volume
/// reader: NRRD, NIfTI, INR): `values` has sizes[0]*sizes[1]*sizes[2] entries, i fastest;
/// sample (i, j, k) is voxel Coord(i, j, k), all active, world = A * (i, j, k) + t; the
/// background is the mean of the boundary voxels; grid class fog volume, named `name`.
/// `source` starts every error message (e.g. "NIfTI 'head.nii'"). Min and max are returned
/// when asked. @throw IoError for NaN/Inf values, a size mismatch or a singular map
openvdb::FloatGrid::Ptr denseVolumeGrid(const std::vector<double>& values,
                                        const std::array<std::size_t, 3>& sizes,
                                        const Eigen::Matrix3d& A, const Eigen::Vector3d& t,
                                        const std::string& source, const std::string& name,
                                        double* minValue = nullptr, double* maxValue = nullptr);

/// @brief Options for writing.
struct NrrdWriteOptions {
    std::string type = "float";    ///< "float" or "double"
    bool gzip = false;             ///< gzip encoding (else raw)
    /// extra `key:=value` lines (e.g. "columns" of a table)
    std::map<std::string, std::string> keyValues;
    std::vector<std::string> comments;  ///< `# ...` lines
};

/// @brief Write values (axis 0 fastest) as a NRRD with `sizes`, attached data, little endian.
/// No spatial fields. Through writeAtomically. @throw IoError / ConfigError
void writeNrrdArray(const std::filesystem::path& path, const std::vector<double>& data,
                    const std::vector<std::size_t>& sizes, const NrrdWriteOptions& options = {});

/// @brief Write the voxels of `grid` inside the index box `bbox` (inclusive, as OpenVDB's
/// CoordBBox) as a 3D NRRD with `space directions` / `space origin` of the grid's affine map,
/// so that `readNrrd` (and Teem) see the same world coordinates: world of sample (i,j,k) =
/// worldFromIndex(bbox.min() + (i,j,k)). Inactive voxels write their stored value (the
/// background outside the tree). @throw ConfigError when the map is not affine; IoError
void writeNrrd(const std::filesystem::path& path, const openvdb::FloatGrid& grid,
               const openvdb::CoordBBox& bbox, const NrrdWriteOptions& options = {});
/// @brief writeNrrd over the grid's active voxel bounding box.
void writeNrrd(const std::filesystem::path& path, const openvdb::FloatGrid& grid,
               const NrrdWriteOptions& options = {});

}  // namespace curvflow::curvature
