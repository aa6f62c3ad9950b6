// SPDX-License-Identifier: Apache-2.0
#include "levelset/scenes.h"

#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/MeshToVolume.h>
#include <openvdb/tools/VolumeToMesh.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>

#include "curvature/util/error.h"
#include "levelset/narrow_band.h"

namespace curvflow::levelset {

namespace {
using openvdb::Vec3d;

// ---- shapes (world units, DESIGN-free constants documented in scenes.h) ----
constexpr double kTorusRing = 0.7, kTorusTube = 0.3;
const Vec3d kBoxHalf(1.0, 0.55, 0.55);
constexpr double kCylRadius = 0.4, kCylHalfLength = 0.9;

double boxDistance(const Vec3d& p, const Vec3d& half) {
    const Vec3d q(std::abs(p[0]) - half[0], std::abs(p[1]) - half[1], std::abs(p[2]) - half[2]);
    const Vec3d qp(std::max(q[0], 0.0), std::max(q[1], 0.0), std::max(q[2], 0.0));
    return qp.length() + std::min(std::max(q[0], std::max(q[1], q[2])), 0.0);
}

double cylinderDistance(const Vec3d& p, double radius, double halfLength) {
    const double dr = std::sqrt(p[0] * p[0] + p[1] * p[1]) - radius;
    const double dz = std::abs(p[2]) - halfLength;
    const double outside = std::hypot(std::max(dr, 0.0), std::max(dz, 0.0));
    return outside + std::min(std::max(dr, dz), 0.0);
}

/// Longest side of each scene's bounding box (world units).
constexpr double kLongestSide = 2.0;

std::uint64_t splitmix64(std::uint64_t x) {
    x += 0x9e3779b97f4a7c15ull;
    x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
    x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
    return x ^ (x >> 31);
}

/// Uniform in [-1, 1], a pure function of (seed, ijk): independent of threads and order.
double hashNoise(std::uint64_t seed, const openvdb::Coord& ijk) {
    std::uint64_t h = splitmix64(seed);
    h = splitmix64(h ^ std::uint64_t(std::uint32_t(ijk[0])));
    h = splitmix64(h ^ (std::uint64_t(std::uint32_t(ijk[1])) << 21));
    h = splitmix64(h ^ (std::uint64_t(std::uint32_t(ijk[2])) << 42));
    return double(h >> 11) * (2.0 / double(1ull << 53)) - 1.0;
}

int parseInt(const std::string& key, const std::string& v) {
    try {
        std::size_t used = 0;
        const long x = std::stol(v, &used);
        if (used == v.size()) return static_cast<int>(x);
    } catch (const std::exception&) {
    }
    throw ConfigError("scene spec: " + key + "=" + v + " is not an integer");
}

double parseDouble(const std::string& key, const std::string& v) {
    try {
        std::size_t used = 0;
        const double x = std::stod(v, &used);
        if (used == v.size() && std::isfinite(x)) return x;
    } catch (const std::exception&) {
    }
    throw ConfigError("scene spec: " + key + "=" + v + " is not a number");
}
}  // namespace

double SceneSpec::voxelSize() const { return kLongestSide / double(voxels); }

std::string SceneSpec::toString() const {
    std::ostringstream os;
    os << name << ",voxels=" << voxels << ",noise=" << noiseVoxels << ",seed=" << seed
       << ",band=" << halfWidthVoxels;
    return os.str();
}

const std::vector<std::string>& sceneNames() {
    static const std::vector<std::string> names = {"sphere", "torus", "csg"};
    return names;
}

SceneSpec parseSceneSpec(const std::string& spec) {
    SceneSpec s;
    std::stringstream ss(spec);
    std::string part;
    bool first = true;
    while (std::getline(ss, part, ',')) {
        if (first) {
            s.name = part;
            first = false;
            continue;
        }
        const auto eq = part.find('=');
        CF_CHECK(ConfigError, eq != std::string::npos, "scene spec '", spec, "': '", part,
                 "' is not key=value [hint: e.g. csg,voxels=64,noise=0.5,seed=1]");
        const std::string key = part.substr(0, eq), value = part.substr(eq + 1);
        if (key == "voxels") s.voxels = parseInt(key, value);
        else if (key == "noise") s.noiseVoxels = parseDouble(key, value);
        else if (key == "seed") s.seed = static_cast<std::uint64_t>(parseInt(key, value));
        else if (key == "band") s.halfWidthVoxels = parseInt(key, value);
        else
            throw ConfigError("scene spec '" + spec + "': unknown key '" + key +
                              "' [hint: voxels, noise, seed, band]");
    }
    const auto& names = sceneNames();
    CF_CHECK(ConfigError, std::find(names.begin(), names.end(), s.name) != names.end(),
             "unknown scene '", s.name, "' [hint: sphere, torus, csg]");
    CF_CHECK(ConfigError, s.voxels >= 8 && s.voxels <= 4096, "scene voxels=", s.voxels,
             " out of range [8, 4096]");
    CF_CHECK(ConfigError, s.noiseVoxels >= 0.0 && s.noiseVoxels <= 3.0, "scene noise=",
             s.noiseVoxels, " voxels out of range [0, 3]");
    CF_CHECK(ConfigError, s.halfWidthVoxels >= 2 && s.halfWidthVoxels <= 32, "scene band=",
             s.halfWidthVoxels, " out of range [2, 32]");
    return s;
}

double sceneDistance(const SceneSpec& spec, const Vec3d& p) {
    if (spec.name == "sphere") return p.length() - 1.0;
    if (spec.name == "torus") {
        const double q = std::sqrt(p[0] * p[0] + p[1] * p[1]) - kTorusRing;
        return std::hypot(q, p[2]) - kTorusTube;
    }
    if (spec.name == "csg") {
        return std::min(boxDistance(p, kBoxHalf), cylinderDistance(p, kCylRadius, kCylHalfLength));
    }
    throw ConfigError("unknown scene '" + spec.name + "'");
}

openvdb::FloatGrid::Ptr makeScene(const std::string& spec) {
    return makeScene(parseSceneSpec(spec));
}

openvdb::FloatGrid::Ptr makeScene(const SceneSpec& spec) {
    sceneDistance(spec, Vec3d(0.0));  // validates the name
    const double dx = spec.voxelSize();
    const float background = float(spec.halfWidthVoxels * dx);
    auto grid = openvdb::FloatGrid::create(background);
    grid->setTransform(openvdb::math::Transform::createLinearTransform(dx));
    grid->setGridClass(openvdb::GRID_LEVEL_SET);
    grid->setName("surface");
    // Sample the exact distance in the band: a one-time dense sweep of the bounding box.
    const int n = static_cast<int>(std::ceil(0.5 * kLongestSide / dx)) + spec.halfWidthVoxels + 2;
    auto acc = grid->getAccessor();
    for (int i = -n; i <= n; ++i) {
        for (int j = -n; j <= n; ++j) {
            for (int k = -n; k <= n; ++k) {
                const openvdb::Coord ijk(i, j, k);
                const double d = sceneDistance(spec, Vec3d(i * dx, j * dx, k * dx));
                if (std::abs(d) >= background) continue;  // signedFloodFill sets the rest
                double v = d;
                if (spec.noiseVoxels > 0.0) v += spec.noiseVoxels * dx * hashNoise(spec.seed, ijk);
                acc.setValue(ijk, float(std::clamp(v, -double(background), double(background))));
            }
        }
    }
    openvdb::tools::signedFloodFill(grid->tree());
    openvdb::tools::pruneLevelSet(grid->tree());
    // Noise breaks |grad phi| = 1: renormalise so iteration 0 is a signed distance.
    if (spec.noiseVoxels > 0.0) renormalize(*grid, 4);
    return grid;
}

std::vector<CreaseSample> sceneCreases(const SceneSpec& spec) {
    std::vector<CreaseSample> out;
    if (spec.name != "csg") return out;
    const double r2 = 1.0 / std::sqrt(2.0);
    const double bx = kBoxHalf[0], by = kBoxHalf[1], bz = kBoxHalf[2];
    for (int sx = -1; sx <= 1; sx += 2) {
        for (int s = -1; s <= 1; s += 2) {
            // Box edges along z at (+-1, +-0.55, 0) and along y at (+-1, 0, +-0.55).
            out.push_back({Vec3d(sx * bx, s * by, 0.0), Vec3d(sx * r2, s * r2, 0.0), true});
            out.push_back({Vec3d(sx * bx, 0.0, s * bz), Vec3d(sx * r2, 0.0, s * r2), true});
            // Box edges along x at x = +-0.7 (away from the cylinder).
            for (int sz = -1; sz <= 1; sz += 2) {
                out.push_back({Vec3d(sx * 0.7, s * by, sz * bz), Vec3d(0.0, s * r2, sz * r2), true});
            }
        }
    }
    for (int sz = -1; sz <= 1; sz += 2) {
        for (int q = 0; q < 4; ++q) {  // cylinder cap rims (convex)
            const double c = std::cos(q * 0.5 * M_PI), s = std::sin(q * 0.5 * M_PI);
            out.push_back({Vec3d(kCylRadius * c, kCylRadius * s, sz * kCylHalfLength),
                           Vec3d(c * r2, s * r2, sz * r2), true});
        }
        for (int sx = -1; sx <= 1; sx += 2) {  // where the cylinder leaves the box (concave)
            out.push_back({Vec3d(sx * kCylRadius, 0.0, sz * bz), Vec3d(sx * r2, 0.0, sz * r2),
                           false});
        }
    }
    return out;
}

double creaseOffsetVoxels(const openvdb::FloatGrid& phi, const CreaseSample& c) {
    const double dx = phi.voxelSize()[0];
    const int w = std::max(2, bandHalfWidthVoxels(phi));
    openvdb::tools::GridSampler<openvdb::FloatGrid, openvdb::tools::BoxSampler> sampler(phi);
    const double step = 0.05;
    const int n = static_cast<int>(w / step);
    double best = std::numeric_limits<double>::quiet_NaN();
    double prevS = -n * step, prevV = sampler.wsSample(c.pointWorld + c.probeDir * (prevS * dx));
    for (int i = -n + 1; i <= n; ++i) {
        const double s = i * step;
        const double v = sampler.wsSample(c.pointWorld + c.probeDir * (s * dx));
        if ((prevV < 0.0) != (v < 0.0)) {
            const double t = prevS + (s - prevS) * prevV / (prevV - v);
            if (!std::isfinite(best) || std::abs(t) < std::abs(best)) best = t;
        }
        prevS = s;
        prevV = v;
    }
    return best;
}

std::vector<Vec3d> zeroCrossingPoints(const openvdb::FloatGrid& phi) {
    const double dx = phi.voxelSize()[0];
    auto acc = phi.getConstAccessor();
    std::vector<Vec3d> out;
    for (auto it = phi.cbeginValueOn(); it; ++it) {
        const double p = *it;
        if (!(std::abs(p) < dx)) continue;
        const openvdb::Coord ijk = it.getCoord();
        Vec3d g;
        for (int a = 0; a < 3; ++a) {
            openvdb::Coord qp = ijk, qm = ijk;
            qp[a] += 1;
            qm[a] -= 1;
            g[a] = (acc.getValue(qp) - acc.getValue(qm)) / (2.0 * dx);
        }
        const double g2 = g.lengthSqr();
        if (!(g2 > 0.0) || !std::isfinite(g2)) continue;
        out.push_back(phi.transform().indexToWorld(ijk) - g * (p / g2));  // onto phi = 0
    }
    return out;
}

ShapeError shapeError(const openvdb::FloatGrid& phi, const SceneSpec& truth) {
    const double dx = phi.voxelSize()[0];
    ShapeError e;
    double sumSq = 0.0;
    for (const Vec3d& x : zeroCrossingPoints(phi)) {
        const double d = std::abs(sceneDistance(truth, x)) / dx;
        sumSq += d * d;
        e.maxVoxels = std::max(e.maxVoxels, d);
        ++e.samples;
    }
    e.rmsVoxels = e.samples ? std::sqrt(sumSq / double(e.samples)) : 0.0;
    return e;
}

// ---- meshes ----
namespace {
using Mesh = TriangleMesh;

/// Counts and corner numbers beyond these are a corrupt file, not a mesh (checked before any
/// allocation; storage then grows only with the data actually read).
constexpr long kMaxElements = 1L << 28;
constexpr long kMaxCorners = 1L << 16;

void addPoint(Mesh& m, double x, double y, double z, const std::string& file) {
    const openvdb::Vec3s p{float(x), float(y), float(z)};
    CF_CHECK(IoError, std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]), file,
             ": vertex ", m.points.size(), " is not finite (", x, ", ", y, ", ", z, ")");
    m.points.push_back(p);
}

void addPolygon(Mesh& m, const std::vector<long>& idx, const std::string& file) {
    CF_CHECK(IoError, idx.size() >= 3, file, ": face with ", idx.size(), " corners");
    for (long i : idx) {
        CF_CHECK(IoError, i >= 0 && std::size_t(i) < m.points.size(), file,
                 ": face index ", i, " out of range (", m.points.size(), " vertices)");
    }
    for (std::size_t k = 1; k + 1 < idx.size(); ++k) {  // fan
        m.triangles.emplace_back(openvdb::Index32(idx[0]), openvdb::Index32(idx[k]),
                                 openvdb::Index32(idx[k + 1]));
    }
}

/// A whole-token integer within [lo, hi], else IoError naming `what`.
long parseIndex(const std::string& tok, long lo, long hi, const std::string& file,
                const char* what) {
    errno = 0;
    char* end = nullptr;
    const long v = std::strtol(tok.c_str(), &end, 10);
    CF_CHECK(IoError, !tok.empty() && end && *end == '\0' && errno == 0 && v >= lo && v <= hi,
             file, ": ", what, " '", tok, "' is not an integer in [", lo, ", ", hi, "]");
    return v;
}

void checkCount(long n, long lo, const std::string& file, const char* what) {
    CF_CHECK(IoError, n >= lo && n <= kMaxElements, file, ": ", what, " ", n, " out of range [",
             lo, ", ", kMaxElements, "]");
}

Mesh readObj(std::istream& in, const std::string& file) {
    Mesh m;
    std::string line;
    while (std::getline(in, line)) {
        std::istringstream ls(line);
        std::string tag;
        ls >> tag;
        if (tag == "v") {
            double x, y, z;
            CF_CHECK(IoError, bool(ls >> x >> y >> z), file, ": bad vertex line '",
                     line.substr(0, 80), "'");
            addPoint(m, x, y, z, file);
        } else if (tag == "f") {
            std::vector<long> idx;
            std::string tok;
            while (ls >> tok) {
                CF_CHECK(IoError, idx.size() < std::size_t(kMaxCorners), file,
                         ": face with more than ", kMaxCorners, " corners");
                const long i = parseIndex(tok.substr(0, tok.find('/')), -kMaxElements,
                                          kMaxElements, file, "face index");
                CF_CHECK(IoError, i != 0, file, ": face index 0 (OBJ indices start at 1)");
                idx.push_back(i > 0 ? i - 1 : long(m.points.size()) + i);  // 1-based or relative
            }
            addPolygon(m, idx, file);
        }
    }
    return m;
}

Mesh readOff(std::istream& in, const std::string& file) {
    Mesh m;
    std::string magic;
    in >> magic;
    CF_CHECK(IoError, magic == "OFF", file, ": not an OFF file (first word '",
             magic.substr(0, 40), "')");
    long nv = 0, nf = 0, ne = 0;
    CF_CHECK(IoError, bool(in >> nv >> nf >> ne), file, ": bad OFF counts");
    checkCount(nv, 1, file, "OFF vertex count");
    checkCount(nf, 1, file, "OFF face count");
    for (long i = 0; i < nv; ++i) {
        double x, y, z;
        CF_CHECK(IoError, bool(in >> x >> y >> z), file, ": truncated vertex list");
        addPoint(m, x, y, z, file);
    }
    for (long f = 0; f < nf; ++f) {
        long k;
        CF_CHECK(IoError, bool(in >> k), file, ": truncated face list");
        CF_CHECK(IoError, k >= 3 && k <= kMaxCorners, file, ": face ", f, " with ", k,
                 " corners");
        std::vector<long> idx;
        for (long c = 0; c < k; ++c) {
            long i;
            CF_CHECK(IoError, bool(in >> i), file, ": truncated face");
            idx.push_back(i);
        }
        std::string rest;
        std::getline(in, rest);  // optional colour
        addPolygon(m, idx, file);
    }
    return m;
}

/// PLY: ascii or binary_little_endian; vertex x y z (float/double), face list of indices.
Mesh readPly(std::istream& in, const std::string& file) {
    std::string line;
    std::getline(in, line);
    CF_CHECK(IoError, line.rfind("ply", 0) == 0, file, ": not a PLY file");
    std::string format;
    long nv = 0, nf = 0;
    std::string current;
    std::vector<std::string> vertexTypes, vertexNames;
    std::string faceCountType, faceIndexType;
    bool ended = false;
    while (std::getline(in, line)) {
        if (!line.empty() && line.back() == '\r') line.pop_back();
        std::istringstream ls(line);
        std::string tag;
        ls >> tag;
        if (tag == "format") ls >> format;
        else if (tag == "element") {
            long n = -1;
            ls >> current >> n;
            if (current == "vertex") nv = n;
            else if (current == "face") nf = n;
        } else if (tag == "property") {
            std::string type;
            ls >> type;
            if (current == "vertex") {
                std::string name;
                ls >> name;
                vertexTypes.push_back(type);
                vertexNames.push_back(name);
            } else if (current == "face" && type == "list") {
                ls >> faceCountType >> faceIndexType;
            }
        } else if (tag == "end_header") {
            ended = true;
            break;
        }
    }
    CF_CHECK(IoError, ended, file, ": PLY header without end_header");
    CF_CHECK(IoError, format == "ascii" || format == "binary_little_endian", file,
             ": PLY format '", format.substr(0, 40),
             "' not supported [hint: ascii or binary_little_endian]");
    CF_CHECK(IoError, nv > 0 && nf > 0, file, ": PLY without vertices or faces");
    checkCount(nv, 1, file, "PLY vertex count");
    checkCount(nf, 1, file, "PLY face count");
    auto sizeOf = [&](const std::string& t) -> int {
        if (t == "char" || t == "uchar" || t == "int8" || t == "uint8") return 1;
        if (t == "short" || t == "ushort" || t == "int16" || t == "uint16") return 2;
        if (t == "int" || t == "uint" || t == "float" || t == "int32" || t == "uint32" ||
            t == "float32") return 4;
        if (t == "double" || t == "float64") return 8;
        throw IoError(file + ": PLY type '" + t.substr(0, 40) + "' not supported");
    };
    for (const std::string& t : vertexTypes) sizeOf(t);
    auto readBinary = [&](const std::string& t) -> double {
        unsigned char b[8] = {0};
        const int n = sizeOf(t);
        in.read(reinterpret_cast<char*>(b), n);
        CF_CHECK(IoError, bool(in), file, ": truncated PLY body");
        if (t == "float" || t == "float32") { float f; std::memcpy(&f, b, 4); return f; }
        if (t == "double" || t == "float64") { double d; std::memcpy(&d, b, 8); return d; }
        if (t == "char" || t == "int8") return double(static_cast<signed char>(b[0]));
        if (n == 1) return double(b[0]);
        if (t == "short" || t == "int16") { std::int16_t v; std::memcpy(&v, b, 2); return v; }
        if (n == 2) { std::uint16_t v; std::memcpy(&v, b, 2); return v; }
        if (t == "int" || t == "int32") { std::int32_t v; std::memcpy(&v, b, 4); return v; }
        std::uint32_t v;
        std::memcpy(&v, b, 4);
        return v;
    };
    /// an integer-valued count or index, range-checked before the conversion to long
    auto asInteger = [&](double v, double lo, double hi, const char* what) -> long {
        CF_CHECK(IoError, std::isfinite(v) && v == std::floor(v) && v >= lo && v <= hi, file,
                 ": PLY ", what, " ", v, " is not an integer in [", lo, ", ", hi, "]");
        return long(v);
    };
    const bool binary = format != "ascii";
    Mesh m;
    for (long i = 0; i < nv; ++i) {
        double xyz[3] = {0, 0, 0};
        for (std::size_t p = 0; p < vertexTypes.size(); ++p) {
            double v;
            if (binary) v = readBinary(vertexTypes[p]);
            else CF_CHECK(IoError, bool(in >> v), file, ": truncated PLY vertex");
            if (vertexNames[p] == "x") xyz[0] = v;
            if (vertexNames[p] == "y") xyz[1] = v;
            if (vertexNames[p] == "z") xyz[2] = v;
        }
        addPoint(m, xyz[0], xyz[1], xyz[2], file);
    }
    CF_CHECK(IoError, !faceCountType.empty(), file, ": PLY face element without an index list");
    sizeOf(faceCountType);
    sizeOf(faceIndexType);
    for (long f = 0; f < nf; ++f) {
        double kv;
        if (binary) kv = readBinary(faceCountType);
        else CF_CHECK(IoError, bool(in >> kv), file, ": truncated PLY face");
        const long k = asInteger(kv, 3, double(kMaxCorners), "face corner count");
        std::vector<long> idx;
        for (long c = 0; c < k; ++c) {
            double iv;
            if (binary) iv = readBinary(faceIndexType);
            else CF_CHECK(IoError, bool(in >> iv), file, ": truncated PLY face");
            idx.push_back(asInteger(iv, 0, double(kMaxElements), "face index"));
        }
        addPolygon(m, idx, file);
    }
    return m;
}
}  // namespace

TriangleMesh readMesh(std::istream& in, const std::string& format, const std::string& name) {
    Mesh m;
    if (format == "obj") m = readObj(in, name);
    else if (format == "off") m = readOff(in, name);
    else if (format == "ply") m = readPly(in, name);
    else throw IoError("mesh '" + name + "': unknown format '" + format + "' [hint: obj ply off]");
    CF_CHECK(IoError, !m.points.empty() && !m.triangles.empty(), name, ": mesh has no faces");
    return m;
}

openvdb::FloatGrid::Ptr meshToLevelSet(const std::filesystem::path& path, int voxelsAcross,
                                       int halfWidthVoxels) {
    CF_CHECK(ConfigError, voxelsAcross >= 8, "voxels across must be >= 8, got ", voxelsAcross);
    CF_CHECK(ConfigError, halfWidthVoxels >= 2, "band half-width must be >= 2");
    std::ifstream in(path, std::ios::binary);
    CF_CHECK(IoError, bool(in), "cannot open mesh '", path.string(), "'");
    std::string ext = path.extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
    if (ext != ".obj" && ext != ".off" && ext != ".ply") {
        throw IoError("mesh '" + path.string() + "': unknown extension [hint: .obj .ply .off]");
    }
    const Mesh m = readMesh(in, ext.substr(1), path.string());
    openvdb::BBoxd box;
    for (const auto& p : m.points) box.expand(openvdb::Vec3d(p));
    const double longest = box.extents()[box.maxExtent()];
    CF_CHECK(IoError, longest > 0.0 && std::isfinite(longest), path.string(),
             ": degenerate or non-finite bounding box");
    const double dx = longest / voxelsAcross;
    double farthest = 0.0;
    for (int c = 0; c < 3; ++c) {
        farthest = std::max({farthest, std::abs(box.min()[c]), std::abs(box.max()[c])});
    }
    CF_CHECK(IoError, farthest / dx < double(1 << 28), path.string(),
             ": the mesh lies too far from the origin for its size (", farthest, " vs ",
             longest, " across) [hint: centre it]");
    auto xform = openvdb::math::Transform::createLinearTransform(dx);
    std::vector<openvdb::Vec4I> quads;  // meshToLevelSet takes world-space points
    auto grid = openvdb::tools::meshToLevelSet<openvdb::FloatGrid>(
        *xform, m.points, m.triangles, quads, float(halfWidthVoxels));
    grid->setName("surface");
    return grid;
}

openvdb::FloatGrid::Ptr volumeToLevelSet(const openvdb::FloatGrid& volume, double iso,
                                         bool insideHigher, int halfWidthVoxels) {
    CF_CHECK(ConfigError, halfWidthVoxels >= 2, "band half-width must be >= 2");
    CF_CHECK(ConfigError, std::isfinite(iso), "isovalue must be finite");
    // volumeToMesh extracts the crossing (inside = below iso) by dual contouring with
    // interpolation; meshToLevelSet rebuilds a signed-distance band from it, with inside
    // found by flood fill, so which side is "higher" only matters for an open surface.
    std::vector<openvdb::Vec3s> points;
    std::vector<openvdb::Vec3I> triangles;
    std::vector<openvdb::Vec4I> quads;
    if (insideHigher) {
        openvdb::FloatGrid::Ptr neg = volume.deepCopy();
        for (auto it = neg->tree().beginValueAll(); it; ++it) it.setValue(-*it);
        neg->tree().root().setBackground(-volume.background(), false);
        openvdb::tools::volumeToMesh(*neg, points, triangles, quads, -iso, 0.0, true);
    } else {
        openvdb::tools::volumeToMesh(volume, points, triangles, quads, iso, 0.0, true);
    }
    CF_CHECK(ConfigError, !points.empty(), "no voxel of '", volume.getName(),
             "' crosses the isovalue ", iso, " [hint: check --iso against the value range]");
    const openvdb::math::Transform& xform = volume.transform();  // points are world space
    auto grid = openvdb::tools::meshToLevelSet<openvdb::FloatGrid>(xform, points, triangles,
                                                                   quads, float(halfWidthVoxels));
    grid->setName("surface");
    return grid;
}

}  // namespace curvflow::levelset
