// SPDX-License-Identifier: Apache-2.0
/// @file tests/support/scanner_files.h
/// @brief Write small NIfTI-1, Inrimage, NRRD and gzip files byte by byte in tests (no binary
/// blobs in the repository): the tests then read them back through the real readers.
#pragma once

#include <zlib.h>

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

namespace curvflow::test {

inline void writeBytes(const std::filesystem::path& p, const std::string& bytes) {
    std::ofstream out(p, std::ios::binary);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

inline std::string gzipString(const std::string& raw) {
    z_stream zs{};
    deflateInit2(&zs, Z_DEFAULT_COMPRESSION, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY);
    std::string out(deflateBound(&zs, static_cast<uLong>(raw.size())) + 64, '\0');
    zs.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(raw.data()));
    zs.avail_in = static_cast<uInt>(raw.size());
    zs.next_out = reinterpret_cast<Bytef*>(&out[0]);
    zs.avail_out = static_cast<uInt>(out.size());
    deflate(&zs, Z_FINISH);
    out.resize(out.size() - zs.avail_out);
    deflateEnd(&zs);
    return out;
}

template <class T>
std::string rawBytes(const std::vector<T>& v) {
    std::string s(v.size() * sizeof(T), '\0');
    if (!v.empty()) std::memcpy(&s[0], v.data(), s.size());
    return s;
}

/// The fields of a NIfTI-1 header that the tests set (everything else zero).
struct NiftiSpec {
    int dim[8] = {3, 1, 1, 1, 1, 1, 1, 1};
    int datatype = 16, bitpix = 32;        ///< float32
    float pixdim[8] = {1, 1, 1, 1, 1, 1, 1, 1};
    float voxOffset = 352;
    float sclSlope = 0, sclInter = 0;
    int qformCode = 0, sformCode = 0;
    float quatern[3] = {0, 0, 0}, qoffset[3] = {0, 0, 0};
    float srow[3][4] = {{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 0}};
    std::string magic = std::string("n+1\0", 4);
};

/// Header (348 bytes, host = little endian), a 4-byte empty extension, then `data`.
inline std::string niftiBytes(const NiftiSpec& s, const std::string& data) {
    std::string h(348, '\0');
    auto put32 = [&](std::size_t off, std::int32_t v) { std::memcpy(&h[off], &v, 4); };
    auto put16 = [&](std::size_t off, int v) {
        const std::int16_t x = static_cast<std::int16_t>(v);
        std::memcpy(&h[off], &x, 2);
    };
    auto putf = [&](std::size_t off, float v) { std::memcpy(&h[off], &v, 4); };
    put32(0, 348);
    for (int d = 0; d < 8; ++d) put16(40 + 2 * d, s.dim[d]);
    put16(70, s.datatype);
    put16(72, s.bitpix);
    for (int d = 0; d < 8; ++d) putf(76 + 4 * d, s.pixdim[d]);
    putf(108, s.voxOffset);
    putf(112, s.sclSlope);
    putf(116, s.sclInter);
    put16(252, s.qformCode);
    put16(254, s.sformCode);
    for (int q = 0; q < 3; ++q) putf(256 + 4 * q, s.quatern[q]);
    for (int q = 0; q < 3; ++q) putf(268 + 4 * q, s.qoffset[q]);
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 4; ++c) putf(280 + 16 * r + 4 * c, s.srow[r][c]);
    }
    std::memcpy(&h[344], s.magic.data(), 4);
    std::string pad(static_cast<std::size_t>(s.voxOffset) > 348 ? static_cast<std::size_t>(s.voxOffset) - 348 : 0, '\0');
    return h + pad + data;
}

/// An Inrimage header of `lines` (KEY=VALUE, without the newline), padded to 256 bytes.
inline std::string inrHeader(const std::vector<std::string>& lines) {
    std::string h = "#INRIMAGE-4#{\n";
    for (const std::string& l : lines) h += l + "\n";
    const std::string end = "##}\n";
    std::size_t total = h.size() + end.size();
    total = (total + 255) / 256 * 256;
    h += std::string(total - h.size() - end.size(), '\n');
    return h + end;
}

}  // namespace curvflow::test
