// SPDX-License-Identifier: Apache-2.0
/// @file curvature/volume_io_write.cc
/// @brief NRRD writing (see volume_io.h for the conventions): raw or gzip, little-endian,
/// float or double, the grid's affine map as space directions and origin.
#include <openvdb/math/Maps.h>
#include <zlib.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <sstream>

#include "curvature/util/atomic_file.h"
#include "curvature/util/error.h"
#include "curvature/volume_io.h"

namespace curvflow::curvature {

namespace fs = std::filesystem;

namespace {

bool hostLittleEndian() {
    const std::uint16_t one = 1;
    unsigned char b;
    std::memcpy(&b, &one, 1);
    return b == 1;
}

std::string formatDouble(double v) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.17g", v);
    return buf;
}

std::string gzipBytes(const std::string& raw) {
    z_stream zs{};
    if (deflateInit2(&zs, Z_DEFAULT_COMPRESSION, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY) !=
        Z_OK) {
        throw IoError("zlib deflateInit failed");
    }
    std::string out;
    out.resize(deflateBound(&zs, static_cast<uLong>(raw.size())) + 64);
    zs.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(raw.data()));
    zs.avail_in = static_cast<uInt>(raw.size());
    zs.next_out = reinterpret_cast<Bytef*>(&out[0]);
    zs.avail_out = static_cast<uInt>(out.size());
    const int rc = deflate(&zs, Z_FINISH);
    const std::size_t n = out.size() - zs.avail_out;
    deflateEnd(&zs);
    if (rc != Z_STREAM_END) throw IoError("zlib deflate failed");
    out.resize(n);
    return out;
}

std::string encodeValues(const std::vector<double>& data, const NrrdWriteOptions& options) {
    std::string raw;
    const bool swap = !hostLittleEndian();
    if (options.type == "float") {
        raw.resize(data.size() * 4);
        for (std::size_t i = 0; i < data.size(); ++i) {
            const float f = static_cast<float>(data[i]);
            unsigned char b[4];
            std::memcpy(b, &f, 4);
            if (swap) std::reverse(b, b + 4);
            std::memcpy(&raw[i * 4], b, 4);
        }
    } else {
        raw.resize(data.size() * 8);
        for (std::size_t i = 0; i < data.size(); ++i) {
            unsigned char b[8];
            std::memcpy(b, &data[i], 8);
            if (swap) std::reverse(b, b + 8);
            std::memcpy(&raw[i * 8], b, 8);
        }
    }
    return options.gzip ? gzipBytes(raw) : raw;
}

std::string headerStart(const std::vector<std::size_t>& sizes, const NrrdWriteOptions& options) {
    CF_CHECK(ConfigError, options.type == "float" || options.type == "double",
             "NRRD write: type must be 'float' or 'double', got '", options.type, "'");
    CF_CHECK(ConfigError, !sizes.empty(), "NRRD write: no sizes");
    std::ostringstream os;
    os << "NRRD0004\n# Complete NRRD file format specification at:\n"
          "# http://teem.sourceforge.net/nrrd/format.html\n";
    for (const std::string& c : options.comments) os << "# " << c << "\n";
    os << "type: " << options.type << "\ndimension: " << sizes.size() << "\nsizes:";
    for (std::size_t s : sizes) os << " " << s;
    os << "\n";
    return os.str();
}

std::string headerEnd(const NrrdWriteOptions& options) {
    std::ostringstream os;
    os << "endian: little\nencoding: " << (options.gzip ? "gzip" : "raw") << "\n";
    for (const auto& [k, v] : options.keyValues) os << k << ":=" << v << "\n";
    os << "\n";
    return os.str();
}

}  // namespace

void writeNrrdArray(const fs::path& path, const std::vector<double>& data,
                    const std::vector<std::size_t>& sizes, const NrrdWriteOptions& options) {
    std::size_t n = 1;
    for (std::size_t s : sizes) n *= s;
    CF_CHECK(ConfigError, n == data.size(), "NRRD write '", path.string(), "': sizes give ", n,
             " values, got ", data.size());
    const std::string contents = headerStart(sizes, options) + headerEnd(options) +
                                 encodeValues(data, options);
    writeFileAtomically(path, contents);
}

void writeNrrd(const fs::path& path, const openvdb::FloatGrid& grid, const openvdb::CoordBBox& bbox,
               const NrrdWriteOptions& options) {
    CF_CHECK(ConfigError, !bbox.empty(), "NRRD write '", path.string(), "': empty box (grid '",
             grid.getName(), "' has no active voxels?)");
    CF_CHECK(ConfigError, grid.transform().isLinear(), "NRRD write '", path.string(),
             "': grid '", grid.getName(), "' has a non-affine transform");
    const openvdb::math::Mat4d m = grid.transform().baseMap()->getAffineMap()->getMat4();
    const openvdb::Coord lo = bbox.min(), dim = bbox.dim();
    const std::vector<std::size_t> sizes = {static_cast<std::size_t>(dim[0]),
                                            static_cast<std::size_t>(dim[1]),
                                            static_cast<std::size_t>(dim[2])};
    std::vector<double> data(sizes[0] * sizes[1] * sizes[2]);
    openvdb::FloatGrid::ConstAccessor acc = grid.getConstAccessor();
    std::size_t idx = 0;
    for (int k = 0; k < dim[2]; ++k) {
        for (int j = 0; j < dim[1]; ++j) {
            for (int i = 0; i < dim[0]; ++i) {
                data[idx++] = acc.getValue(lo + openvdb::Coord(i, j, k));
            }
        }
    }
    const openvdb::Vec3d origin = grid.transform().indexToWorld(openvdb::Vec3d(lo[0], lo[1], lo[2]));
    std::ostringstream os;
    os << headerStart(sizes, options) << "space dimension: 3\nspace directions:";
    for (int c = 0; c < 3; ++c) {  // column c of worldFromIndex = row c of the row-vector matrix
        os << " (" << formatDouble(m(c, 0)) << "," << formatDouble(m(c, 1)) << ","
           << formatDouble(m(c, 2)) << ")";
    }
    os << "\nkinds: domain domain domain\nspace origin: ("
       << formatDouble(origin[0]) << "," << formatDouble(origin[1]) << ","
       << formatDouble(origin[2]) << ")\n";
    const std::string contents = os.str() + headerEnd(options) + encodeValues(data, options);
    writeFileAtomically(path, contents);
}

void writeNrrd(const fs::path& path, const openvdb::FloatGrid& grid,
               const NrrdWriteOptions& options) {
    writeNrrd(path, grid, grid.evalActiveVoxelBoundingBox(), options);
}

}  // namespace curvflow::curvature
