// SPDX-License-Identifier: Apache-2.0
/// @file curvature/volume_io.cc
/// @brief NRRD reading (see volume_io.h for what is supported and the conventions); the
/// writing is volume_io_write.cc.
#include "curvature/volume_io.h"

#include <openvdb/math/Maps.h>
#include <Eigen/LU>
#include <tbb/parallel_for.h>
#include <zlib.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <limits>
#include <sstream>

#include "curvature/util/error.h"

namespace curvflow::curvature {

namespace fs = std::filesystem;

namespace {

[[noreturn]] void fail(const fs::path& file, const std::string& what) {
    throw IoError(detail::concat("NRRD '", file.string(), "': ", what));
}

std::string trim(std::string_view s) {
    std::size_t a = 0, b = s.size();
    while (a < b && std::isspace(static_cast<unsigned char>(s[a]))) ++a;
    while (b > a && std::isspace(static_cast<unsigned char>(s[b - 1]))) --b;
    return std::string(s.substr(a, b - a));
}

std::string lower(std::string s) {
    for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return s;
}

/// NRRD type names (all aliases of the spec) -> canonical name.
std::string canonicalType(const std::string& raw) {
    const std::string t = lower(trim(raw));
    static const std::map<std::string, std::string> kTypes = {
        {"signed char", "char"}, {"int8", "char"}, {"int8_t", "char"}, {"char", "char"},
        {"uchar", "uchar"}, {"unsigned char", "uchar"}, {"uint8", "uchar"}, {"uint8_t", "uchar"},
        {"short", "short"}, {"short int", "short"}, {"signed short", "short"},
        {"signed short int", "short"}, {"int16", "short"}, {"int16_t", "short"},
        {"ushort", "ushort"}, {"unsigned short", "ushort"}, {"unsigned short int", "ushort"},
        {"uint16", "ushort"}, {"uint16_t", "ushort"},
        {"int", "int"}, {"signed int", "int"}, {"int32", "int"}, {"int32_t", "int"},
        {"uint", "uint"}, {"unsigned int", "uint"}, {"uint32", "uint"}, {"uint32_t", "uint"},
        {"longlong", "longlong"}, {"long long", "longlong"}, {"long long int", "longlong"},
        {"signed long long", "longlong"}, {"signed long long int", "longlong"},
        {"int64", "longlong"}, {"int64_t", "longlong"},
        {"ulonglong", "ulonglong"}, {"unsigned long long", "ulonglong"},
        {"unsigned long long int", "ulonglong"}, {"uint64", "ulonglong"},
        {"uint64_t", "ulonglong"},
        {"float", "float"}, {"double", "double"},
    };
    auto it = kTypes.find(t);
    return it == kTypes.end() ? std::string() : it->second;
}

int typeSize(const std::string& type) {
    if (type == "char" || type == "uchar") return 1;
    if (type == "short" || type == "ushort") return 2;
    if (type == "int" || type == "uint" || type == "float") return 4;
    return 8;  // longlong, ulonglong, double
}

std::vector<double> parseNumbers(const fs::path& file, const std::string& field,
                                 const std::string& value) {
    std::vector<double> out;
    std::istringstream is(value);
    std::string tok;
    while (is >> tok) {
        const std::string lt = lower(tok);
        if (lt == "nan") {
            out.push_back(std::numeric_limits<double>::quiet_NaN());
            continue;
        }
        char* end = nullptr;
        const double v = std::strtod(tok.c_str(), &end);
        if (end == tok.c_str() || *end != '\0') {
            fail(file, detail::concat("field '", field, "': '", tok, "' is not a number"));
        }
        out.push_back(v);
    }
    return out;
}

/// The one number of a single-valued field, finite and within [lo, hi].
double singleNumber(const fs::path& file, const std::string& field, const std::string& value,
                    double lo, double hi) {
    const std::vector<double> v = parseNumbers(file, field, value);
    if (v.size() != 1 || !std::isfinite(v[0]) || v[0] < lo || v[0] > hi) {
        fail(file, detail::concat("field '", field, "': '", value, "' must be one number in [",
                                  lo, ", ", hi, "]"));
    }
    return v[0];
}

/// Largest number of values an array may hold (2^31: 16 GiB as doubles) and largest size of
/// one axis; checked before anything is allocated, so an absurd header is an error, not a
/// std::bad_alloc.
constexpr std::size_t kMaxElements = std::size_t(1) << 31;
constexpr double kMaxAxisSize = double(1 << 30);

/// "(1,0,0) none (0,0,1.5)" -> per axis vectors (empty for none).
std::vector<std::vector<double>> parseVectors(const fs::path& file, const std::string& field,
                                              const std::string& value) {
    std::vector<std::vector<double>> out;
    std::size_t i = 0;
    while (i < value.size()) {
        if (std::isspace(static_cast<unsigned char>(value[i]))) {
            ++i;
            continue;
        }
        if (value[i] == '(') {
            const std::size_t close = value.find(')', i);
            if (close == std::string::npos) {
                fail(file, detail::concat("field '", field, "': missing ')' in '", value, "'"));
            }
            std::string inner = value.substr(i + 1, close - i - 1);
            std::replace(inner.begin(), inner.end(), ',', ' ');
            out.push_back(parseNumbers(file, field, inner));
            i = close + 1;
        } else {
            std::size_t end = i;
            while (end < value.size() && !std::isspace(static_cast<unsigned char>(value[end]))) {
                ++end;
            }
            const std::string tok = lower(value.substr(i, end - i));
            if (tok != "none") {
                fail(file, detail::concat("field '", field, "': expected '(x,y,z)' or 'none', got '",
                                          tok, "'"));
            }
            out.emplace_back();
            i = end;
        }
    }
    return out;
}

std::string readAll(const fs::path& file) {
    std::ifstream in(file, std::ios::binary);
    if (!in) fail(file, "cannot open for reading [hint: check the path]");
    std::string s((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (in.bad()) fail(file, "read error");
    return s;
}

/// Parse a header from `text`; sets `dataOffset` to the first byte after the blank line that
/// ends it (npos when the header runs to the end: detached data).
NrrdHeader parseHeader(const fs::path& file, const std::string& text, std::size_t& dataOffset) {
    NrrdHeader h;
    dataOffset = std::string::npos;
    std::size_t pos = 0;
    auto nextLine = [&](std::string& line) -> bool {
        if (pos >= text.size()) return false;
        std::size_t nl = text.find('\n', pos);
        if (nl == std::string::npos) nl = text.size();
        line = text.substr(pos, nl - pos);
        if (!line.empty() && line.back() == '\r') line.pop_back();
        pos = nl + 1;
        return true;
    };
    std::string line;
    if (!nextLine(line) || line.rfind("NRRD000", 0) != 0 || line.size() != 8) {
        fail(file, "not a NRRD file: the first line must be 'NRRD000N' [hint: is it a .nhdr "
                   "or .nrrd?]");
    }
    bool listMode = false;
    std::vector<std::string> listFiles;
    std::string dataFileSpec;
    while (nextLine(line)) {
        if (listMode) {
            const std::string name = trim(line);
            if (name.empty()) break;
            listFiles.push_back(name);
            continue;
        }
        if (trim(line).empty()) {
            dataOffset = std::min(pos, text.size());
            break;
        }
        if (line[0] == '#') continue;
        const std::size_t kv = line.find(":=");
        const std::size_t colon = line.find(": ");
        if (kv != std::string::npos && (colon == std::string::npos || kv < colon)) {
            h.keyValues[line.substr(0, kv)] = line.substr(kv + 2);
            continue;
        }
        if (colon == std::string::npos) {
            fail(file, detail::concat("malformed header line '", line,
                                      "' (expected 'field: value')"));
        }
        const std::string field = lower(trim(line.substr(0, colon)));
        const std::string value = trim(line.substr(colon + 2));
        h.fields[field] = value;
        if (field == "type") {
            h.type = canonicalType(value);
            if (h.type.empty()) {
                fail(file, detail::concat("unsupported type '", value,
                                          "' (supported: (u)char (u)short (u)int (u)longlong "
                                          "float double)"));
            }
        } else if (field == "sizes") {
            std::size_t total = 1;
            for (double v : parseNumbers(file, field, value)) {
                if (!(v >= 1) || v != std::floor(v)) {
                    fail(file, detail::concat("sizes: '", value, "' must be positive integers"));
                }
                if (v > kMaxAxisSize || double(total) * v > double(kMaxElements)) {
                    fail(file, detail::concat("sizes: '", value, "' is too large (more than ",
                                              kMaxElements, " values) [hint: a corrupt "
                                              "header?]"));
                }
                h.sizes.push_back(static_cast<std::size_t>(v));
                total *= h.sizes.back();
            }
        } else if (field == "encoding") {
            const std::string e = lower(value);
            if (e == "raw") h.encoding = "raw";
            else if (e == "gzip" || e == "gz") h.encoding = "gzip";
            else if (e == "ascii" || e == "text" || e == "txt") h.encoding = "ascii";
            else {
                fail(file, detail::concat("unsupported encoding '", value,
                                          "' (supported: raw, gzip, ascii) [hint: recompress with "
                                          "`unu save -e gzip`]"));
            }
        } else if (field == "endian") {
            const std::string e = lower(value);
            if (e != "little" && e != "big") {
                fail(file, detail::concat("endian must be 'little' or 'big', got '", value, "'"));
            }
            h.endian = e;
        } else if (field == "space") {
            h.space = value;
            h.spaceDimension = 3;  // every named space of the spec is 3D (but a 3D-...-time one)
            const std::string ls = lower(value);
            if (ls.find("time") != std::string::npos) h.spaceDimension = 4;
        } else if (field == "space dimension") {
            h.spaceDimension = static_cast<int>(singleNumber(file, field, value, 1, 16));
        } else if (field == "space directions") {
            h.spaceDirections = parseVectors(file, field, value);
        } else if (field == "space origin") {
            std::vector<std::vector<double>> v = parseVectors(file, field, value);
            if (v.size() != 1 || v[0].empty()) {
                fail(file, detail::concat("space origin: expected one '(x,y,z)', got '", value, "'"));
            }
            h.spaceOrigin = v[0];
        } else if (field == "spacings") {
            h.spacings = parseNumbers(file, field, value);
        } else if (field == "axis mins" || field == "axismins") {
            h.axisMins = parseNumbers(file, field, value);
        } else if (field == "line skip" || field == "lineskip") {
            h.lineSkip = std::lround(singleNumber(file, field, value, 0, 1e15));
        } else if (field == "byte skip" || field == "byteskip") {
            h.byteSkip = std::lround(singleNumber(file, field, value, -1, 1e15));
        } else if (field == "data file" || field == "datafile") {
            dataFileSpec = value;
            if (lower(trim(value)).rfind("list", 0) == 0) listMode = true;
        }
    }
    if (h.type.empty()) fail(file, "missing required field 'type'");
    if (h.sizes.empty()) fail(file, "missing required field 'sizes'");
    if (h.fields.count("dimension")) {
        const double dim = singleNumber(file, "dimension", h.fields["dimension"], 1, 64);
        if (static_cast<std::size_t>(dim) != h.sizes.size()) {
            fail(file, detail::concat("dimension ", dim, " but ", h.sizes.size(), " sizes"));
        }
    } else {
        fail(file, "missing required field 'dimension'");
    }
    if (typeSize(h.type) > 1 && h.encoding != "ascii" && !h.fields.count("endian")) {
        fail(file, detail::concat("type '", h.type, "' needs an 'endian' field"));
    }
    if (!h.spaceDirections.empty() && h.spaceDirections.size() != h.sizes.size()) {
        fail(file, detail::concat("space directions has ", h.spaceDirections.size(),
                                  " entries for ", h.sizes.size(), " axes"));
    }
    // detached data files, relative to the header's folder
    const fs::path dir = file.parent_path();
    auto resolve = [&](const std::string& name) {
        fs::path p(name);
        return p.is_absolute() ? p : dir / p;
    };
    if (listMode) {
        for (const std::string& f : listFiles) h.dataFiles.push_back(resolve(f));
        if (h.dataFiles.empty()) fail(file, "'data file: LIST' names no files");
        if (h.dataFiles.size() > h.elementCount()) {
            fail(file, detail::concat("data file: LIST names ", h.dataFiles.size(),
                                      " files for ", h.elementCount(), " values"));
        }
    } else if (!dataFileSpec.empty()) {
        std::istringstream is(dataFileSpec);
        std::vector<std::string> tok;
        for (std::string t; is >> t;) tok.push_back(t);
        if (tok.size() >= 4 && tok[0].find('%') != std::string::npos) {
            // data file: FORMAT MIN MAX STEP [SUBDIM]
            // the format must hold exactly one integer conversion (%d, %03d, %i, %u, ...)
            const std::string& f = tok[0];
            std::size_t conversions = 0;
            for (std::size_t c = 0; c < f.size(); ++c) {
                if (f[c] != '%') continue;
                if (c + 1 < f.size() && f[c + 1] == '%') { ++c; continue; }
                std::size_t d = c + 1;
                while (d < f.size() && std::isdigit(static_cast<unsigned char>(f[d]))) ++d;
                if (d >= f.size() || (f[d] != 'd' && f[d] != 'i' && f[d] != 'u') || d - c > 4) {
                    fail(file, detail::concat("data file: format '", f, "' must hold one "
                                              "integer conversion such as %03d"));
                }
                ++conversions;
                c = d;
            }
            if (conversions != 1) {
                fail(file, detail::concat("data file: format '", f, "' must hold exactly one "
                                          "integer conversion such as %03d"));
            }
            const double range = 1e9;
            const long lo = std::lround(singleNumber(file, "data file min", tok[1], -range, range));
            const long hi = std::lround(singleNumber(file, "data file max", tok[2], -range, range));
            const long step = std::lround(singleNumber(file, "data file step", tok[3], -range, range));
            if (step == 0 || (hi - lo) / step < 0) {
                fail(file, detail::concat("data file: bad range '", dataFileSpec, "'"));
            }
            const std::size_t nFiles = static_cast<std::size_t>((hi - lo) / step) + 1;
            if (nFiles > h.elementCount()) {
                fail(file, detail::concat("data file: ", nFiles, " files for ", h.elementCount(),
                                          " values"));
            }
            for (long i = lo; step > 0 ? i <= hi : i >= hi; i += step) {
                char buf[4096];
                std::snprintf(buf, sizeof buf, f.c_str(), static_cast<int>(i));
                h.dataFiles.push_back(resolve(buf));
            }
        } else {
            h.dataFiles.push_back(resolve(dataFileSpec));
        }
    } else if (dataOffset == std::string::npos) {
        fail(file, "no data: neither attached data after a blank line nor a 'data file' field");
    }
    return h;
}

/// Inflate gzip / zlib data (concatenated members allowed).
/// Stops once `limit` bytes are out (the rest is not needed), so a gzip bomb costs nothing.
std::string gunzip(const fs::path& file, const char* data, std::size_t size, std::size_t limit) {
    std::string out;
    z_stream zs{};
    if (inflateInit2(&zs, 15 + 32) != Z_OK) fail(file, "zlib inflateInit failed");
    zs.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(data));
    zs.avail_in = static_cast<uInt>(size);
    char buf[1 << 16];
    for (;;) {
        zs.next_out = reinterpret_cast<Bytef*>(buf);
        zs.avail_out = sizeof buf;
        const int rc = inflate(&zs, Z_NO_FLUSH);
        out.append(buf, sizeof buf - zs.avail_out);
        if (out.size() >= limit) break;
        if (rc == Z_STREAM_END) {
            if (zs.avail_in == 0) break;
            inflateReset(&zs);  // another gzip member follows
            continue;
        }
        if (rc != Z_OK) {
            inflateEnd(&zs);
            fail(file, detail::concat("gzip data is corrupt or truncated (zlib: ",
                                      zs.msg ? zs.msg : "error", ")"));
        }
        if (zs.avail_in == 0 && zs.avail_out != 0) {
            inflateEnd(&zs);
            fail(file, "gzip data is truncated");
        }
    }
    inflateEnd(&zs);
    return out;
}

std::size_t skipLines(const std::string& s, std::size_t pos, long lines) {
    for (long i = 0; i < lines && pos < s.size(); ++i) {
        const std::size_t nl = s.find('\n', pos);
        pos = nl == std::string::npos ? s.size() : nl + 1;
    }
    return pos;
}

template <class T>
void convert(const char* bytes, std::size_t n, bool swap, double* out) {
    for (std::size_t i = 0; i < n; ++i) {
        unsigned char b[sizeof(T)];
        std::memcpy(b, bytes + i * sizeof(T), sizeof(T));
        if (swap) std::reverse(b, b + sizeof(T));
        T v;
        std::memcpy(&v, b, sizeof(T));
        out[i] = static_cast<double>(v);
    }
}

void decodeBinary(const std::string& type, const char* bytes, std::size_t n, bool swap,
                  double* out) {
    if (type == "char") convert<std::int8_t>(bytes, n, swap, out);
    else if (type == "uchar") convert<std::uint8_t>(bytes, n, swap, out);
    else if (type == "short") convert<std::int16_t>(bytes, n, swap, out);
    else if (type == "ushort") convert<std::uint16_t>(bytes, n, swap, out);
    else if (type == "int") convert<std::int32_t>(bytes, n, swap, out);
    else if (type == "uint") convert<std::uint32_t>(bytes, n, swap, out);
    else if (type == "longlong") convert<std::int64_t>(bytes, n, swap, out);
    else if (type == "ulonglong") convert<std::uint64_t>(bytes, n, swap, out);
    else if (type == "float") convert<float>(bytes, n, swap, out);
    else convert<double>(bytes, n, swap, out);
}

bool hostLittleEndian() {
    const std::uint16_t one = 1;
    unsigned char b;
    std::memcpy(&b, &one, 1);
    return b == 1;
}

/// Decode `count` values from one chunk of file contents starting at `pos`.
void decodeChunk(const fs::path& file, const NrrdHeader& h, const std::string& contents,
                 std::size_t pos, std::size_t count, double* out) {
    pos = skipLines(contents, pos, h.lineSkip);
    const std::size_t esize = static_cast<std::size_t>(typeSize(h.type));
    const bool swap = (h.endian == "little") != hostLittleEndian();
    if (h.encoding == "ascii") {
        if (h.byteSkip > 0) pos = std::min(contents.size(), pos + static_cast<std::size_t>(h.byteSkip));
        const char* p = contents.c_str() + pos;
        const char* end = contents.c_str() + contents.size();
        for (std::size_t i = 0; i < count; ++i) {
            while (p < end && (std::isspace(static_cast<unsigned char>(*p)) || *p == ',')) ++p;
            if (p >= end) {
                fail(file, detail::concat("ascii data ends after ", i, " of ", count, " values"));
            }
            char* e = nullptr;
            out[i] = std::strtod(p, &e);
            if (e == p) fail(file, detail::concat("ascii data: value ", i, " is not a number"));
            p = e;
        }
        return;
    }
    const std::size_t need = count * esize;
    if (h.encoding == "raw") {
        std::size_t start = pos;
        if (h.byteSkip == -1) {
            if (contents.size() < need) {
                fail(file, detail::concat("data is ", contents.size(), " bytes, need ", need));
            }
            start = contents.size() - need;
        } else {
            start += static_cast<std::size_t>(std::max(0L, h.byteSkip));
        }
        if (start > contents.size() || contents.size() - start < need) {
            fail(file, detail::concat("data is truncated: ", start > contents.size() ? 0 :
                                      contents.size() - start, " bytes, need ", need, " (",
                                      count, " x ", h.type, ")"));
        }
        decodeBinary(h.type, contents.data() + start, count, swap, out);
        return;
    }
    // gzip: line skip before, byte skip after decompression
    if (h.byteSkip == -1) {
        fail(file, "byte skip -1 is only allowed with raw encoding");
    }
    if (pos > contents.size()) pos = contents.size();
    const std::string raw = gunzip(file, contents.data() + pos, contents.size() - pos,
                                   need + static_cast<std::size_t>(h.byteSkip));
    std::size_t start = 0;
    start = static_cast<std::size_t>(std::max(0L, h.byteSkip));
    if (start > raw.size() || raw.size() - start < need) {
        fail(file, detail::concat("decompressed data is ", raw.size(), " bytes, need ",
                                  need + start, " (", count, " x ", h.type, ")"));
    }
    decodeBinary(h.type, raw.data() + start, count, swap, out);
}

/// The affine worldFromIndex of a volume's three spatial axes (first, second, third of `axes`).
void affineOf(const fs::path& file, const NrrdHeader& h, const int axes[3], Eigen::Matrix3d& A,
              Eigen::Vector3d& t) {
    A.setIdentity();
    t.setZero();
    if (!h.spaceDirections.empty()) {
        if (h.spaceDimension != 3) {
            fail(file, detail::concat("space dimension ", h.spaceDimension,
                                      " not supported (need 3)"));
        }
        for (int c = 0; c < 3; ++c) {
            const std::vector<double>& d = h.spaceDirections[axes[c]];
            if (d.size() != 3) {
                fail(file, detail::concat("space directions: spatial axis ", axes[c],
                                          " needs a 3-vector, got ", d.empty() ? "none" : "a vector of the wrong length"));
            }
            for (int r = 0; r < 3; ++r) A(r, c) = d[r];
        }
        if (!h.spaceOrigin.empty()) {
            if (h.spaceOrigin.size() != 3) fail(file, "space origin needs 3 components");
            for (int r = 0; r < 3; ++r) t[r] = h.spaceOrigin[r];
        }
    } else {
        for (int c = 0; c < 3; ++c) {
            const std::size_t a = static_cast<std::size_t>(axes[c]);
            if (a < h.spacings.size() && std::isfinite(h.spacings[a])) A(c, c) = h.spacings[a];
            if (a < h.axisMins.size() && std::isfinite(h.axisMins[a])) t[c] = h.axisMins[a];
        }
    }
    if (!A.allFinite() || !t.allFinite()) fail(file, "space directions/origin are not finite");
    if (!(std::abs(A.determinant()) > 0.0)) {
        fail(file, "space directions are singular (zero volume voxels)");
    }
}

/// Refuse, before anything is allocated, a header that claims more values than `available`
/// bytes of data could hold (raw: exactly; gzip: zlib's best ratio is about 1032:1; ascii:
/// at least one character per value).
void checkDataFits(const fs::path& file, const NrrdHeader& h, std::size_t count,
                   std::size_t available) {
    const double need = double(count) * typeSize(h.type);
    double capacity = double(available);
    if (h.encoding == "gzip") capacity = 1100.0 * double(available) + 65536.0;
    if (h.encoding == "ascii") capacity = double(available) * typeSize(h.type);
    if (need > capacity) {
        fail(file, detail::concat("the header claims ", count, " values (sizes", [&] {
                                      std::string s;
                                      for (std::size_t v : h.sizes) s += " " + std::to_string(v);
                                      return s;
                                  }(), ") but the data is only ", available, " bytes (",
                                  h.encoding, ") [hint: truncated file or wrong sizes]"));
    }
}

}  // namespace

std::size_t NrrdHeader::elementCount() const {
    std::size_t n = 1;
    for (std::size_t s : sizes) n *= s;
    return n;
}

NrrdHeader readNrrdHeader(const fs::path& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) fail(path, "cannot open for reading [hint: check the path]");
    // Read only up to the blank line (headers are small; stop at the data).
    std::string text, line;
    while (std::getline(in, line)) {
        text += line;
        text += '\n';
        std::string l = line;
        if (!l.empty() && l.back() == '\r') l.pop_back();
        if (trim(l).empty()) break;
        if (text.size() > (1u << 24)) fail(path, "header longer than 16 MiB");
    }
    std::size_t offset = 0;
    return parseHeader(path, text, offset);
}

NrrdArray readNrrdArray(const fs::path& path) {
    const std::string contents = readAll(path);
    NrrdArray a;
    std::size_t offset = 0;
    a.header = parseHeader(path, contents, offset);
    const NrrdHeader& h = a.header;
    const std::size_t count = h.elementCount();
    std::size_t available = 0;
    if (h.dataFiles.empty()) {
        available = contents.size() - std::min(offset, contents.size());
    } else {
        for (const fs::path& df : h.dataFiles) {
            std::error_code ec;
            if (!fs::is_regular_file(df, ec)) {
                fail(path, detail::concat("cannot read its data file '", df.string(), "' (",
                                          fs::exists(df, ec) ? "not a regular file" : "missing",
                                          ") [hint: detached data is relative to the header's "
                                          "folder]"));
            }
            available += static_cast<std::size_t>(fs::file_size(df, ec));
        }
    }
    checkDataFits(path, h, count, available);
    try {
        a.data.resize(count);
    } catch (const std::bad_alloc&) {
        fail(path, detail::concat("not enough memory for ", count, " values"));
    }
    if (h.dataFiles.empty()) {
        decodeChunk(path, h, contents, offset, count, a.data.data());
        return a;
    }
    if (count % h.dataFiles.size() != 0) {
        fail(path, detail::concat(count, " values do not split evenly over ", h.dataFiles.size(),
                                  " data files"));
    }
    const std::size_t per = count / h.dataFiles.size();
    for (std::size_t f = 0; f < h.dataFiles.size(); ++f) {
        const fs::path& df = h.dataFiles[f];
        std::string data;
        try {
            data = readAll(df);
        } catch (const IoError&) {
            fail(path, detail::concat("cannot read its data file '", df.string(),
                                      "' [hint: detached data is relative to the header's folder]"));
        }
        decodeChunk(df, h, data, 0, per, a.data.data() + f * per);
    }
    return a;
}

openvdb::FloatGrid::Ptr denseVolumeGrid(const std::vector<double>& values,
                                        const std::array<std::size_t, 3>& sizes,
                                        const Eigen::Matrix3d& A, const Eigen::Vector3d& t,
                                        const std::string& source, const std::string& name,
                                        double* minValue, double* maxValue) {
    for (std::size_t s : sizes) {
        if (s < 1 || s > (std::size_t(1) << 30)) {
            throw IoError(detail::concat(source, ": axis size ", s, " out of range [1, 2^30]"));
        }
    }
    if (values.size() != sizes[0] * sizes[1] * sizes[2]) {
        throw IoError(detail::concat(source, ": ", values.size(), " values for ", sizes[0], " x ",
                                     sizes[1], " x ", sizes[2], " voxels"));
    }
    if (!A.allFinite() || !t.allFinite() || !(std::abs(A.determinant()) > 0.0)) {
        throw IoError(source + ": the index-to-world map is singular or not finite");
    }
    const int nx = static_cast<int>(sizes[0]), ny = static_cast<int>(sizes[1]),
              nz = static_cast<int>(sizes[2]);
    double lo = 0.0, hi = 0.0;

    // min, max, background = mean of the boundary voxels
    const std::vector<double>& d = values;
    auto at = [&](int i, int j, int k) {
        return d[(static_cast<std::size_t>(k) * ny + j) * nx + i];
    };
    lo = std::numeric_limits<double>::infinity();
    hi = -lo;
    for (double v : d) {
        if (!std::isfinite(v)) throw IoError(source + ": data contains NaN or infinity");
        lo = std::min(lo, v);
        hi = std::max(hi, v);
    }
    double edgeSum = 0.0;
    std::size_t edgeCount = 0;
    for (int k = 0; k < nz; ++k) {
        for (int j = 0; j < ny; ++j) {
            const bool faceJK = k == 0 || k == nz - 1 || j == 0 || j == ny - 1;
            for (int i = 0; i < nx; i += (faceJK || nx == 1) ? 1 : nx - 1) {
                edgeSum += at(i, j, k);
                ++edgeCount;
            }
        }
    }
    const float background = static_cast<float>(edgeSum / static_cast<double>(edgeCount));

    // dense fill, one leaf per 8^3 block, blocks built in parallel
    using LeafT = openvdb::FloatTree::LeafNodeType;
    constexpr int kDim = LeafT::DIM;
    const int bx = (nx + kDim - 1) / kDim, by = (ny + kDim - 1) / kDim, bz = (nz + kDim - 1) / kDim;
    std::vector<LeafT*> leaves(static_cast<std::size_t>(bx) * by * bz, nullptr);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.size()),
                      [&](const tbb::blocked_range<std::size_t>& r) {
        for (std::size_t b = r.begin(); b != r.end(); ++b) {
            const int ib = static_cast<int>(b % bx), jb = static_cast<int>((b / bx) % by),
                      kb = static_cast<int>(b / (static_cast<std::size_t>(bx) * by));
            const openvdb::Coord o(ib * kDim, jb * kDim, kb * kDim);
            auto* leaf = new LeafT(o, background, false);
            for (int x = 0; x < kDim; ++x) {
                const int i = o[0] + x;
                if (i >= nx) break;
                for (int y = 0; y < kDim; ++y) {
                    const int j = o[1] + y;
                    if (j >= ny) break;
                    for (int z = 0; z < kDim; ++z) {
                        const int k = o[2] + z;
                        if (k >= nz) break;
                        leaf->setValueOn(LeafT::coordToOffset(openvdb::Coord(i, j, k)),
                                         static_cast<float>(at(i, j, k)));
                    }
                }
            }
            leaves[b] = leaf;
        }
    });
    openvdb::FloatGrid::Ptr grid = openvdb::FloatGrid::create(background);
    for (LeafT* leaf : leaves) grid->tree().addLeaf(leaf);

    openvdb::math::Mat4d m = openvdb::math::Mat4d::identity();  // row-vector: w = i * m
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) m(c, r) = A(r, c);
        m(3, r) = t[r];
    }
    try {  // OpenVDB refuses nearly singular maps (|det| ~ 1e-8, tiny scales) with its own
           // exceptions
        openvdb::math::AffineMap::Ptr affine(new openvdb::math::AffineMap(m));
        grid->setTransform(openvdb::math::Transform::Ptr(
            new openvdb::math::Transform(openvdb::math::simplify(affine))));
    } catch (const openvdb::Exception& e) {
        throw IoError(detail::concat(source, ": the index-to-world map is nearly singular "
                                     "(determinant ", A.determinant(), "; OpenVDB: ", e.what(),
                                     ") [hint: check the voxel size / space directions]"));
    }
    grid->setName(name);
    grid->setGridClass(openvdb::GRID_FOG_VOLUME);
    if (minValue) *minValue = lo;
    if (maxValue) *maxValue = hi;
    return grid;
}

NrrdVolume readNrrdVolume(const fs::path& path) {
    NrrdArray a = readNrrdArray(path);
    NrrdVolume vol;
    vol.header = a.header;
    const NrrdHeader& h = vol.header;
    int axes[3];
    if (h.sizes.size() == 3) {
        axes[0] = 0; axes[1] = 1; axes[2] = 2;
    } else if (h.sizes.size() == 4 && h.sizes[0] == 1) {
        axes[0] = 1; axes[1] = 2; axes[2] = 3;
    } else {
        fail(path, detail::concat("a scalar volume needs dimension 3 (or 4 with a first axis of "
                                  "size 1), got ", h.sizes.size(), " axes [hint: `unu slice` or "
                                  "`unu axdelete` the extra axes]"));
    }
    affineOf(path, h, axes, vol.worldFromIndexLinear, vol.worldOrigin);
    vol.grid = denseVolumeGrid(a.data, {h.sizes[axes[0]], h.sizes[axes[1]], h.sizes[axes[2]]},
                               vol.worldFromIndexLinear, vol.worldOrigin,
                               detail::concat("NRRD '", path.string(), "'"), path.stem().string(),
                               &vol.minValue, &vol.maxValue);
    openvdb::FloatGrid::Ptr grid = vol.grid;
    grid->insertMeta("nrrd_file", openvdb::StringMetadata(path.string()));
    return vol;
}

openvdb::FloatGrid::Ptr readNrrd(const fs::path& path) { return readNrrdVolume(path).grid; }

}  // namespace curvflow::curvature
