// SPDX-License-Identifier: Apache-2.0
/// @file curvature/volume_formats.cc
/// @brief NIfTI-1 and Inrimage readers (see volume_formats.h).
#include "curvature/volume_formats.h"

#include <Eigen/LU>
#include <zlib.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <map>
#include <vector>

#include "curvature/util/error.h"
#include "curvature/volume_io.h"

namespace curvflow::curvature {

namespace fs = std::filesystem;

namespace {

constexpr std::size_t kMaxVoxels = std::size_t(1) << 31;

std::string lowerName(const fs::path& p) {
    std::string s = p.filename().string();
    for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return s;
}

bool endsWith(const std::string& s, const std::string& tail) {
    return s.size() >= tail.size() && s.compare(s.size() - tail.size(), tail.size(), tail) == 0;
}

/// Reads a plain or gzip-compressed file sequentially (zlib reads both), in bounded chunks:
/// memory grows only with the bytes the file really holds.
class GzReader {
public:
    GzReader(const fs::path& path, std::string source) : mSource(std::move(source)) {
        std::error_code ec;
        if (!fs::exists(path, ec)) throw IoError(mSource + ": no such file");
        if (!fs::is_regular_file(path, ec)) throw IoError(mSource + ": not a regular file");
        mFile = gzopen(path.c_str(), "rb");
        if (!mFile) throw IoError(mSource + ": cannot open for reading");
    }
    ~GzReader() {
        if (mFile) gzclose(mFile);
    }
    GzReader(const GzReader&) = delete;
    GzReader& operator=(const GzReader&) = delete;

    /// Up to `n` bytes (fewer only at the end of the data). @throw IoError on corrupt gzip
    std::string read(std::size_t n) {
        std::string out;
        while (out.size() < n) {
            const std::size_t chunk = std::min<std::size_t>(n - out.size(), std::size_t(1) << 24);
            const std::size_t old = out.size();
            out.resize(old + chunk);
            const int got = gzread(mFile, &out[old], static_cast<unsigned>(chunk));
            if (got < 0) {
                int errnum = 0;
                const char* msg = gzerror(mFile, &errnum);
                throw IoError(detail::concat(mSource, ": corrupt or truncated gzip data (zlib: ",
                                             msg ? msg : "error", ")"));
            }
            out.resize(old + static_cast<std::size_t>(got));
            if (got == 0) break;
        }
        // zlib reports a truncated gzip stream as an end of file plus an error state
        int errnum = Z_OK;
        const char* msg = gzerror(mFile, &errnum);
        if (errnum != Z_OK && errnum != Z_STREAM_END) {
            throw IoError(detail::concat(mSource, ": corrupt or truncated gzip data (zlib: ",
                                         msg ? msg : "error", ")"));
        }
        return out;
    }
    /// Skip `n` bytes; returns how many were there.
    std::size_t skip(std::size_t n) {
        std::size_t done = 0;
        while (done < n) {
            const std::string s = read(std::min<std::size_t>(n - done, std::size_t(1) << 20));
            if (s.empty()) break;
            done += s.size();
        }
        return done;
    }

private:
    std::string mSource;
    gzFile mFile = nullptr;
};

bool hostIsLittle() {
    const std::uint16_t one = 1;
    unsigned char b;
    std::memcpy(&b, &one, 1);
    return b == 1;
}

template <class T>
T loadAs(const char* p, bool swap) {
    unsigned char b[sizeof(T)];
    std::memcpy(b, p, sizeof(T));
    if (swap) std::reverse(b, b + sizeof(T));
    T v;
    std::memcpy(&v, b, sizeof(T));
    return v;
}

/// Stored element types shared by both formats.
enum class Elem { kU8, kI8, kI16, kU16, kI32, kU32, kI64, kU64, kF32, kF64 };

std::size_t elemSize(Elem e) {
    switch (e) {
        case Elem::kU8: case Elem::kI8: return 1;
        case Elem::kI16: case Elem::kU16: return 2;
        case Elem::kI32: case Elem::kU32: case Elem::kF32: return 4;
        default: return 8;
    }
}

const char* elemName(Elem e) {
    static const char* names[] = {"uint8", "int8", "int16", "uint16", "int32",
                                  "uint32", "int64", "uint64", "float32", "float64"};
    return names[static_cast<int>(e)];
}

std::vector<double> decode(const std::string& bytes, std::size_t count, Elem e, bool swap) {
    std::vector<double> out(count);
    const std::size_t es = elemSize(e);
    for (std::size_t i = 0; i < count; ++i) {
        const char* p = bytes.data() + i * es;
        switch (e) {
            case Elem::kU8: out[i] = static_cast<unsigned char>(*p); break;
            case Elem::kI8: out[i] = static_cast<signed char>(*p); break;
            case Elem::kI16: out[i] = loadAs<std::int16_t>(p, swap); break;
            case Elem::kU16: out[i] = loadAs<std::uint16_t>(p, swap); break;
            case Elem::kI32: out[i] = loadAs<std::int32_t>(p, swap); break;
            case Elem::kU32: out[i] = loadAs<std::uint32_t>(p, swap); break;
            case Elem::kI64: out[i] = static_cast<double>(loadAs<std::int64_t>(p, swap)); break;
            case Elem::kU64: out[i] = static_cast<double>(loadAs<std::uint64_t>(p, swap)); break;
            case Elem::kF32: out[i] = loadAs<float>(p, swap); break;
            case Elem::kF64: out[i] = loadAs<double>(p, swap); break;
        }
    }
    return out;
}

/// Voxel count of nx*ny*nz, refused beyond kMaxVoxels before anything is allocated.
std::size_t checkedCount(const std::string& source, const std::size_t n[3]) {
    double total = 1.0;
    for (int a = 0; a < 3; ++a) {
        if (n[a] < 1) throw IoError(detail::concat(source, ": axis ", a, " has size 0"));
        total *= double(n[a]);
    }
    if (total > double(kMaxVoxels)) {
        throw IoError(detail::concat(source, ": ", n[0], " x ", n[1], " x ", n[2],
                                     " voxels is too large (more than 2^31) [hint: a corrupt "
                                     "header?]"));
    }
    return n[0] * n[1] * n[2];
}

/// Read exactly `count` elements of `e` or fail naming what was there.
std::string readData(GzReader& r, const std::string& source, const std::size_t n[3],
                     Elem e) {
    const std::size_t count = checkedCount(source, n);
    const std::size_t need = count * elemSize(e);
    std::string bytes = r.read(need);
    if (bytes.size() < need) {
        throw IoError(detail::concat(source, ": data is truncated: ", bytes.size(),
                                     " bytes, need ", need, " (", n[0], " x ", n[1], " x ", n[2],
                                     " x ", elemName(e), ") [hint: wrong sizes or a cut file]"));
    }
    return bytes;
}

ScannerVolume finish(std::vector<double> values, const std::size_t n[3], const Eigen::Matrix3d& A,
                     const Eigen::Vector3d& t, const std::string& source, const fs::path& path,
                     Elem e) {
    ScannerVolume v;
    for (int a = 0; a < 3; ++a) v.sizes[a] = n[a];
    v.worldFromIndexLinear = A;
    v.worldOrigin = t;
    v.type = elemName(e);
    std::string stem = path.filename().string();
    for (const char* ext : {".gz", ".nii", ".inr"}) {
        if (endsWith(lowerName(stem), ext)) stem = stem.substr(0, stem.size() - std::strlen(ext));
    }
    v.grid = denseVolumeGrid(values, {n[0], n[1], n[2]}, A, t, source, stem, &v.minValue,
                             &v.maxValue);
    v.grid->insertMeta("source_file", openvdb::StringMetadata(path.string()));
    return v;
}

}  // namespace

bool isNiftiPath(const fs::path& path) {
    const std::string s = lowerName(path);
    return endsWith(s, ".nii") || endsWith(s, ".nii.gz");
}

bool isInrPath(const fs::path& path) {
    const std::string s = lowerName(path);
    return endsWith(s, ".inr") || endsWith(s, ".inr.gz");
}

// ---- NIfTI-1 ----

ScannerVolume readNiftiVolume(const fs::path& path) {
    const std::string source = detail::concat("NIfTI '", path.string(), "'");
    auto fail = [&](const std::string& what) { throw IoError(source + ": " + what); };
    GzReader r(path, source);
    const std::string h = r.read(348);
    if (h.size() < 348) {
        fail(detail::concat("header is truncated (", h.size(), " of 348 bytes)"));
    }
    bool swap = false;
    const std::int32_t sizeofHdr = loadAs<std::int32_t>(h.data(), false);
    if (sizeofHdr != 348) {
        if (loadAs<std::int32_t>(h.data(), true) == 348) swap = true;
        else fail(detail::concat("not a NIfTI-1 file (sizeof_hdr ", sizeofHdr,
                                 ", expected 348) [hint: NIfTI-2 is not supported]"));
    }
    auto i16 = [&](std::size_t off) { return loadAs<std::int16_t>(h.data() + off, swap); };
    auto f32 = [&](std::size_t off) { return double(loadAs<float>(h.data() + off, swap)); };
    const std::string magic = h.substr(344, 4);
    if (magic == std::string("ni1\0", 4)) {
        fail("a .hdr/.img pair is not supported [hint: convert to a single .nii]");
    }
    if (magic != std::string("n+1\0", 4)) fail("bad magic (expected 'n+1')");

    const int ndim = i16(40);
    if (ndim < 1 || ndim > 7) fail(detail::concat("dim[0] = ", ndim, " (expected 1 to 7)"));
    std::size_t n[3] = {1, 1, 1};
    for (int d = 1; d <= ndim; ++d) {
        const int s = i16(40 + 2 * d);
        if (s < 1) fail(detail::concat("dim[", d, "] = ", s, " (sizes must be positive)"));
        if (d <= 3) n[d - 1] = static_cast<std::size_t>(s);
        else if (s > 1) {
            fail(detail::concat(d == 5 ? "more than one component per voxel" :
                                         "more than three dimensions",
                                " (dim[", d, "] = ", s, "): only scalar 3D volumes are read "
                                "[hint: extract one volume, e.g. with fslroi]"));
        }
    }
    const int datatype = i16(70), bitpix = i16(72);
    static const std::map<int, Elem> kTypes = {
        {2, Elem::kU8}, {256, Elem::kI8}, {4, Elem::kI16}, {512, Elem::kU16},
        {8, Elem::kI32}, {768, Elem::kU32}, {16, Elem::kF32}, {64, Elem::kF64}};
    auto it = kTypes.find(datatype);
    if (it == kTypes.end()) {
        fail(detail::concat("unsupported datatype ", datatype,
                            " (supported: uint8 2, int8 256, int16 4, uint16 512, int32 8, "
                            "uint32 768, float32 16, float64 64)"));
    }
    const Elem e = it->second;
    if (bitpix != static_cast<int>(8 * elemSize(e))) {
        fail(detail::concat("bitpix ", bitpix, " disagrees with datatype ", elemName(e)));
    }
    const double voxOffset = f32(108);
    if (!std::isfinite(voxOffset) || voxOffset < 348 || voxOffset > 1e9 ||
        voxOffset != std::floor(voxOffset)) {
        fail(detail::concat("vox_offset ", voxOffset, " is not a valid data offset (>= 348)"));
    }
    checkedCount(source, n);
    if (r.skip(static_cast<std::size_t>(voxOffset) - 348) !=
        static_cast<std::size_t>(voxOffset) - 348) {
        fail(detail::concat("file ends before vox_offset ", voxOffset));
    }
    std::vector<double> values = decode(readData(r, source, n, e), n[0] * n[1] * n[2], e, swap);
    const double slope = f32(112), inter = f32(116);
    if (std::isfinite(slope) && slope != 0.0) {
        if (!std::isfinite(inter)) fail("scl_inter is not finite");
        for (double& v : values) v = v * slope + inter;
    }

    Eigen::Matrix3d A = Eigen::Matrix3d::Identity();
    Eigen::Vector3d t = Eigen::Vector3d::Zero();
    const int qformCode = i16(252), sformCode = i16(254);
    double pixdim[4];
    for (int d = 0; d < 4; ++d) pixdim[d] = f32(76 + 4 * d);
    auto step = [&](int d) { return std::isfinite(pixdim[d]) && pixdim[d] > 0 ? pixdim[d] : 1.0; };
    if (sformCode > 0) {
        for (int row = 0; row < 3; ++row) {
            for (int c = 0; c < 3; ++c) A(row, c) = f32(280 + 16 * row + 4 * c);
            t[row] = f32(280 + 16 * row + 12);
        }
    } else if (qformCode > 0) {
        double b = f32(256), c = f32(260), d = f32(264);
        double aa = 1.0 - (b * b + c * c + d * d);
        double a;
        if (aa < 1e-7) {  // nifti1_io: a 180-degree rotation; renormalise (b, c, d)
            const double s = 1.0 / std::sqrt(b * b + c * c + d * d);
            b *= s; c *= s; d *= s;
            a = 0.0;
        } else {
            a = std::sqrt(aa);
        }
        Eigen::Matrix3d R;
        R << a * a + b * b - c * c - d * d, 2 * (b * c - a * d), 2 * (b * d + a * c),
             2 * (b * c + a * d), a * a + c * c - b * b - d * d, 2 * (c * d - a * b),
             2 * (b * d - a * c), 2 * (c * d + a * b), a * a + d * d - c * c - b * b;
        const double qfac = pixdim[0] < 0 ? -1.0 : 1.0;
        A = R * Eigen::Vector3d(step(1), step(2), qfac * step(3)).asDiagonal();
        t = Eigen::Vector3d(f32(268), f32(272), f32(276));
    } else {
        A = Eigen::Vector3d(step(1), step(2), step(3)).asDiagonal();
    }
    if (!A.allFinite() || !t.allFinite() || !(std::abs(A.determinant()) > 0.0)) {
        fail(detail::concat(sformCode > 0 ? "sform" : qformCode > 0 ? "qform" : "pixdim",
                            " gives a singular or non-finite index-to-world map"));
    }
    return finish(std::move(values), n, A, t, source, path, e);
}

// ---- Inrimage ----

ScannerVolume readInrVolume(const fs::path& path) {
    const std::string source = detail::concat("INR '", path.string(), "'");
    auto fail = [&](const std::string& what) { throw IoError(source + ": " + what); };
    GzReader r(path, source);
    std::string header;
    for (int block = 0; block < 256; ++block) {
        const std::string b = r.read(256);
        if (b.size() < 256) {
            fail(header.empty() && b.size() < 13 ? "not an Inrimage file (too short)"
                                                 : "header is truncated (no '##}' line)");
        }
        header += b;
        if (block == 0 && header.rfind("#INRIMAGE-4#{", 0) != 0) {
            fail("not an Inrimage file (the first line must be '#INRIMAGE-4#{')");
        }
        if (header.find("##}") != std::string::npos) break;
    }
    const std::size_t endMark = header.find("##}");
    if (endMark == std::string::npos) fail("header longer than 64 KiB (no '##}' line)");

    std::map<std::string, std::string> kv;
    std::size_t pos = header.find('\n');
    while (pos != std::string::npos && pos < endMark) {
        const std::size_t nl = header.find('\n', pos + 1);
        std::string line = header.substr(pos + 1, (nl == std::string::npos ? endMark : nl) - pos - 1);
        pos = nl;
        if (line.empty() || line[0] == '#') continue;
        const std::size_t eq = line.find('=');
        if (eq == std::string::npos) continue;
        kv[line.substr(0, eq)] = line.substr(eq + 1);
    }
    auto number = [&](const std::string& key, double fallback, bool required) -> double {
        auto f = kv.find(key);
        if (f == kv.end()) {
            if (required) fail("missing " + key);
            return fallback;
        }
        char* end = nullptr;
        const double v = std::strtod(f->second.c_str(), &end);
        if (end == f->second.c_str() || !std::isfinite(v)) {
            fail(detail::concat(key, "='", f->second.substr(0, 40), "' is not a number"));
        }
        return v;
    };
    std::size_t n[3];
    const char* dims[3] = {"XDIM", "YDIM", "ZDIM"};
    for (int a = 0; a < 3; ++a) {
        const double v = number(dims[a], 1, a < 2);
        if (!(v >= 1) || v != std::floor(v) || v > double(1 << 30)) {
            fail(detail::concat(dims[a], "=", v, " (sizes must be positive integers)"));
        }
        n[a] = static_cast<std::size_t>(v);
    }
    const double vdim = number("VDIM", 1, false);
    if (vdim != 1) {
        fail(detail::concat("VDIM=", vdim, ": only one component per voxel is read "
                            "[hint: split the vector image]"));
    }
    const std::string type = kv.count("TYPE") ? kv["TYPE"] : std::string();
    const double bits = number("PIXSIZE", 0, true);
    Elem e;
    if (type == "float" && bits == 32) e = Elem::kF32;
    else if (type == "float" && bits == 64) e = Elem::kF64;
    else if (type == "unsigned fixed" && bits == 8) e = Elem::kU8;
    else if (type == "unsigned fixed" && bits == 16) e = Elem::kU16;
    else if (type == "unsigned fixed" && bits == 32) e = Elem::kU32;
    else if (type == "unsigned fixed" && bits == 64) e = Elem::kU64;
    else if (type == "signed fixed" && bits == 8) e = Elem::kI8;
    else if (type == "signed fixed" && bits == 16) e = Elem::kI16;
    else if (type == "signed fixed" && bits == 32) e = Elem::kI32;
    else if (type == "signed fixed" && bits == 64) e = Elem::kI64;
    else {
        fail(detail::concat("unsupported TYPE='", type.substr(0, 40), "' with PIXSIZE=", bits,
                            " bits (supported: unsigned/signed fixed 8-64, float 32/64)"));
    }
    if (kv.count("SCALE") && kv["SCALE"] != "2**0") {
        fail("SCALE='" + kv["SCALE"].substr(0, 40) + "' is not supported (only 2**0)");
    }
    bool little = true;
    if (kv.count("CPU")) {
        const std::string cpu = kv["CPU"];
        if (cpu == "decm" || cpu == "alpha" || cpu == "pc") little = true;
        else if (cpu == "sun" || cpu == "sgi" || cpu == "mips") little = false;
        else fail("unknown CPU='" + cpu.substr(0, 40) + "' (decm alpha pc sun sgi mips)");
    }
    Eigen::Vector3d spacing(number("VX", 1, false), number("VY", 1, false), number("VZ", 1, false));
    if (!(spacing.minCoeff() > 0)) fail("VX, VY, VZ must be positive");
    const Eigen::Vector3d t(number("TX", 0, false), number("TY", 0, false), number("TZ", 0, false));
    // the data starts right after the header block (a multiple of 256 bytes)
    std::vector<double> values =
        decode(readData(r, source, n, e), n[0] * n[1] * n[2], e, little != hostIsLittle());
    return finish(std::move(values), n, spacing.asDiagonal(), t, source, path, e);
}

}  // namespace curvflow::curvature
