// SPDX-License-Identifier: Apache-2.0
/// @file tests/curvature/test_volume_io.cc
/// @brief NRRD reading: every type, both endians, raw/gzip/ascii, attached and detached data,
/// spatial fields -> the grid's affine map; writing round-trips; errors name file and problem.
#include <gtest/gtest.h>
#include <unistd.h>
#include <zlib.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "curvature/util/error.h"
#include "curvature/volume_io.h"

namespace fs = std::filesystem;
using namespace curvflow;
using namespace curvflow::curvature;

namespace {

fs::path testDir() {
    static const fs::path dir = [] {
        const fs::path d = fs::temp_directory_path() /
                           ("curvflow-test-volume-io-" + std::to_string(::getpid()));
        fs::remove_all(d);
        fs::create_directories(d);
        return d;
    }();
    return dir;
}

void writeBytes(const fs::path& p, const std::string& bytes) {
    std::ofstream out(p, std::ios::binary);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

template <class T>
std::string pack(const std::vector<double>& v, bool bigEndian) {
    std::string s;
    for (double x : v) {
        T t = static_cast<T>(x);
        unsigned char b[sizeof(T)];
        std::memcpy(b, &t, sizeof(T));
        if (bigEndian) std::reverse(b, b + sizeof(T));
        s.append(reinterpret_cast<char*>(b), sizeof(T));
    }
    return s;
}

std::string gz(const std::string& raw) {
    z_stream zs{};
    deflateInit2(&zs, 6, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY);
    std::string out(deflateBound(&zs, raw.size()) + 64, '\0');
    zs.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(raw.data()));
    zs.avail_in = static_cast<uInt>(raw.size());
    zs.next_out = reinterpret_cast<Bytef*>(&out[0]);
    zs.avail_out = static_cast<uInt>(out.size());
    deflate(&zs, Z_FINISH);
    out.resize(out.size() - zs.avail_out);
    deflateEnd(&zs);
    return out;
}

/// Values of a 3x4x5 test volume: v(i,j,k) = i + 10 j + 100 k - 50 (fits every signed type).
std::vector<double> values(bool isUnsigned) {
    std::vector<double> v;
    for (int k = 0; k < 5; ++k)
        for (int j = 0; j < 4; ++j)
            for (int i = 0; i < 3; ++i) v.push_back(i + 10 * j + (isUnsigned ? 0 : 100 * k - 50));
    return v;
}

std::string header(const std::string& type, const std::string& endian, const std::string& enc,
                   const std::string& extra = {}) {
    return "NRRD0004\n# test\ntype: " + type + "\ndimension: 3\nsizes: 3 4 5\nendian: " + endian +
           "\nencoding: " + enc + "\n" + extra;
}

template <class T>
void checkType(const std::string& typeName, bool isUnsigned) {
    const std::vector<double> v = values(isUnsigned || sizeof(T) == 1);
    for (bool big : {false, true}) {
        for (const std::string enc : {"raw", "gzip"}) {
            const std::string bytes = pack<T>(v, big);
            const fs::path p = testDir() / (typeName + (big ? "-big-" : "-little-") + enc + ".nrrd");
            writeBytes(p, header(typeName, big ? "big" : "little", enc) + "\n" +
                              (enc == "gzip" ? gz(bytes) : bytes));
            SCOPED_TRACE(p.string());
            const NrrdArray a = readNrrdArray(p);
            ASSERT_EQ(a.data.size(), v.size());
            for (std::size_t i = 0; i < v.size(); ++i) ASSERT_EQ(a.data[i], static_cast<double>(static_cast<T>(v[i])));
            const NrrdVolume vol = readNrrdVolume(p);
            ASSERT_TRUE(vol.grid);
            EXPECT_EQ(vol.grid->activeVoxelCount(), 60u);
            EXPECT_EQ(vol.grid->tree().getValue(openvdb::Coord(2, 3, 4)),
                      static_cast<float>(static_cast<T>(v[59])));
            EXPECT_EQ(vol.grid->tree().getValue(openvdb::Coord(1, 2, 0)),
                      static_cast<float>(static_cast<T>(v[1 + 3 * 2])));
        }
    }
}

}  // namespace

TEST(VolumeIo, EveryTypeBothEndiansRawAndGzip) {
    checkType<std::int8_t>("signed char", false);
    checkType<std::uint8_t>("uchar", true);
    checkType<std::int16_t>("short", false);
    checkType<std::uint16_t>("unsigned short", true);
    checkType<std::int32_t>("int32", false);
    checkType<std::uint32_t>("uint", true);
    checkType<std::int64_t>("int64", false);
    checkType<float>("float", false);
    checkType<double>("double", false);
}

TEST(VolumeIo, AsciiEncoding) {
    const fs::path p = testDir() / "ascii.nrrd";
    std::string text;
    for (double x : values(false)) text += std::to_string(x) + "\n";
    writeBytes(p, "NRRD0001\ntype: float\ndimension: 3\nsizes: 3 4 5\nencoding: ascii\n\n" + text);
    const NrrdArray a = readNrrdArray(p);
    EXPECT_EQ(a.data, values(false));
}

TEST(VolumeIo, DetachedDataSingleListAndFormat) {
    const std::vector<double> v = values(false);
    const std::string bytes = pack<std::int16_t>(v, false);
    // single file, relative to the header's folder, with byte skip
    fs::create_directories(testDir() / "det");
    writeBytes(testDir() / "det" / "vol.raw", "JUNK" + bytes);
    writeBytes(testDir() / "det" / "vol.nhdr",
               header("short", "little", "raw", "byte skip: 4\ndata file: vol.raw\n"));
    EXPECT_EQ(readNrrdArray(testDir() / "det" / "vol.nhdr").data, v);
    // byte skip -1: data at the end
    writeBytes(testDir() / "det" / "end.nhdr",
               header("short", "little", "raw", "byte skip: -1\ndata file: vol.raw\n"));
    EXPECT_EQ(readNrrdArray(testDir() / "det" / "end.nhdr").data, v);
    // gzip detached with line skip
    writeBytes(testDir() / "det" / "vol.gzraw", "line one\nline two\n" + gz(bytes));
    writeBytes(testDir() / "det" / "gz.nhdr",
               header("short", "little", "gzip", "line skip: 2\ndata file: ./vol.gzraw\n"));
    EXPECT_EQ(readNrrdArray(testDir() / "det" / "gz.nhdr").data, v);
    // one file per slice: LIST and the printf form
    const std::size_t slice = 12 * 2;
    std::string list;
    for (int k = 0; k < 5; ++k) {
        const std::string name = "slice" + std::to_string(k) + ".raw";
        writeBytes(testDir() / "det" / name, bytes.substr(k * slice, slice));
        list += name + "\n";
    }
    writeBytes(testDir() / "det" / "list.nhdr",
               header("short", "little", "raw", "data file: LIST\n" + list));
    EXPECT_EQ(readNrrdArray(testDir() / "det" / "list.nhdr").data, v);
    writeBytes(testDir() / "det" / "fmt.nhdr",
               header("short", "little", "raw", "data file: slice%d.raw 0 4 1 2\n"));
    EXPECT_EQ(readNrrdArray(testDir() / "det" / "fmt.nhdr").data, v);
}

TEST(VolumeIo, SpaceDirectionsAndOriginGiveTheAffineMap) {
    const std::vector<double> v = values(false);
    const fs::path p = testDir() / "space.nrrd";
    // rotated about z by 90 degrees, anisotropic 0.957 x 0.957 x 1.5 (the head CT's voxels)
    writeBytes(p, header("float", "little", "raw",
                         "space: left-posterior-superior\nspace directions: (0,0.957,0) "
                         "(-0.957,0,0) (0,0,1.5)\nspace origin: (10,-20,30.5)\n") +
                      "\n" + pack<float>(v, false));
    const NrrdVolume vol = readNrrdVolume(p);
    const openvdb::Vec3d w = vol.grid->transform().indexToWorld(openvdb::Vec3d(1, 2, 3));
    EXPECT_NEAR(w[0], 10 - 2 * 0.957, 1e-12);
    EXPECT_NEAR(w[1], -20 + 1 * 0.957, 1e-12);
    EXPECT_NEAR(w[2], 30.5 + 3 * 1.5, 1e-12);
    EXPECT_TRUE(vol.grid->transform().isLinear());
    EXPECT_EQ(vol.header.space, "left-posterior-superior");
    EXPECT_DOUBLE_EQ(vol.minValue, -50);
    EXPECT_DOUBLE_EQ(vol.maxValue, 2 + 30 + 400 - 50);

    // spacings + axis mins
    const fs::path q = testDir() / "spacings.nrrd";
    writeBytes(q, header("float", "little", "raw", "spacings: 0.5 2 3\naxis mins: 1 2 3\n") +
                      "\n" + pack<float>(v, false));
    const openvdb::Vec3d w2 = readNrrd(q)->transform().indexToWorld(openvdb::Vec3d(1, 1, 1));
    EXPECT_NEAR(w2[0], 1.5, 1e-12);
    EXPECT_NEAR(w2[1], 4.0, 1e-12);
    EXPECT_NEAR(w2[2], 6.0, 1e-12);

    // 4D with a leading axis of size 1 and a 'none' direction
    const fs::path r = testDir() / "4d.nrrd";
    writeBytes(r, "NRRD0005\ntype: float\ndimension: 4\nsizes: 1 3 4 5\nendian: little\n"
                  "encoding: raw\nspace dimension: 3\nspace directions: none (2,0,0) (0,2,0) "
                  "(0,0,2)\n\n" + pack<float>(v, false));
    const openvdb::FloatGrid::Ptr g4 = readNrrd(r);
    EXPECT_EQ(g4->activeVoxelCount(), 60u);
    EXPECT_NEAR(g4->transform().indexToWorld(openvdb::Vec3d(1, 1, 1))[2], 2.0, 1e-12);
}

TEST(VolumeIo, BackgroundIsTheMeanEdgeValue) {
    // 4^3 volume: 100 on the boundary, 0 inside
    std::vector<double> v(64, 0.0);
    for (int k = 0; k < 4; ++k)
        for (int j = 0; j < 4; ++j)
            for (int i = 0; i < 4; ++i)
                if (i == 0 || i == 3 || j == 0 || j == 3 || k == 0 || k == 3) v[(k * 4 + j) * 4 + i] = 100;
    const fs::path p = testDir() / "edge.nrrd";
    writeBytes(p, "NRRD0004\ntype: double\ndimension: 3\nsizes: 4 4 4\nendian: little\n"
                  "encoding: raw\n\n" + pack<double>(v, false));
    const openvdb::FloatGrid::Ptr g = readNrrd(p);
    EXPECT_FLOAT_EQ(g->background(), 100.0f);
    EXPECT_EQ(g->activeVoxelCount(), 64u);
    EXPECT_FALSE(g->tree().isValueOn(openvdb::Coord(4, 0, 0)));
}

TEST(VolumeIo, WriteRoundTripsGridAndTransform) {
    openvdb::FloatGrid::Ptr g = openvdb::FloatGrid::create(0.0f);
    openvdb::math::Mat4d m = openvdb::math::Mat4d::identity();
    m.preRotate(openvdb::math::Z_AXIS, 0.3);
    m.preScale(openvdb::Vec3d(0.9, 1.1, 1.5));
    m.preShear(openvdb::math::X_AXIS, openvdb::math::Y_AXIS, 0.2);
    m.postTranslate(openvdb::Vec3d(1, 2, 3));
    g->setTransform(openvdb::math::Transform::createLinearTransform(m));
    for (int i = -3; i < 9; ++i)
        for (int j = 2; j < 7; ++j)
            for (int k = 0; k < 4; ++k)
                g->tree().setValue(openvdb::Coord(i, j, k), 0.25f * i - 0.5f * j + 0.125f * k);
    for (bool gzip : {false, true}) {
        NrrdWriteOptions opt;
        opt.gzip = gzip;
        opt.type = gzip ? "double" : "float";
        const fs::path p = testDir() / (gzip ? "rt-gz.nrrd" : "rt.nrrd");
        writeNrrd(p, *g, opt);
        const NrrdVolume vol = readNrrdVolume(p);
        EXPECT_EQ(vol.grid->activeVoxelCount(), g->activeVoxelCount());
        // the NRRD starts at the box minimum: index (0,0,0) of the file is (-3,2,0) of g
        for (int i = 0; i < 12; ++i) {
            const openvdb::Vec3d wf = vol.grid->transform().indexToWorld(openvdb::Vec3d(i, 1, 2));
            const openvdb::Vec3d wg = g->transform().indexToWorld(openvdb::Vec3d(i - 3, 3, 2));
            EXPECT_NEAR((wf - wg).length(), 0.0, 1e-12);
            EXPECT_EQ(vol.grid->tree().getValue(openvdb::Coord(i, 1, 2)),
                      g->tree().getValue(openvdb::Coord(i - 3, 3, 2)));
        }
    }
    // arrays: a 3 x N table of doubles
    const std::vector<double> pts = {0.1, 0.2, 0.3, -1, -2, -3.5};
    NrrdWriteOptions dbl;
    dbl.type = "double";
    writeNrrdArray(testDir() / "pts.nrrd", pts, {3, 2}, dbl);
    const NrrdArray a = readNrrdArray(testDir() / "pts.nrrd");
    EXPECT_EQ(a.data, pts);
    EXPECT_EQ(a.header.sizes, (std::vector<std::size_t>{3, 2}));
}

namespace {
void expectIoError(const fs::path& p, const std::string& contents, const std::string& needle) {
    writeBytes(p, contents);
    try {
        readNrrdVolume(p);
        ADD_FAILURE() << "no error for " << p;
    } catch (const IoError& e) {
        const std::string what = e.what();
        EXPECT_NE(what.find(p.string()), std::string::npos) << what;
        EXPECT_NE(what.find(needle), std::string::npos) << what;
    }
}
}  // namespace

TEST(VolumeIo, ErrorsNameTheFileAndTheProblem) {
    const fs::path d = testDir();
    const std::string data = pack<float>(values(false), false);
    expectIoError(d / "magic.nrrd", "P6\n3 4\n", "NRRD000");
    expectIoError(d / "type.nrrd", header("complex", "little", "raw") + "\n" + data, "unsupported type");
    expectIoError(d / "enc.nrrd", header("float", "little", "bzip2") + "\n" + data, "encoding");
    expectIoError(d / "trunc.nrrd", header("float", "little", "raw") + "\n" + data.substr(0, 100),
                  "truncated");
    expectIoError(d / "gztrunc.nrrd",
                  header("float", "little", "gzip") + "\n" + gz(data).substr(0, 40), "gzip");
    expectIoError(d / "noendian.nrrd",
                  "NRRD0004\ntype: float\ndimension: 3\nsizes: 3 4 5\nencoding: raw\n\n" + data,
                  "endian");
    expectIoError(d / "nodata.nhdr", header("float", "little", "raw"), "no data");
    expectIoError(d / "missing.nhdr", header("float", "little", "raw", "data file: nothere.raw\n"),
                  "nothere.raw");
    expectIoError(d / "dim2.nrrd",
                  "NRRD0004\ntype: float\ndimension: 2\nsizes: 3 20\nendian: little\nencoding: "
                  "raw\n\n" + data, "dimension 3");
    expectIoError(d / "singular.nrrd",
                  header("float", "little", "raw",
                         "space dimension: 3\nspace directions: (1,0,0) (2,0,0) (0,0,1)\n") +
                      "\n" + data, "singular");
    expectIoError(d / "nan.nrrd",
                  header("float", "little", "raw") + "\n" +
                      pack<float>(std::vector<double>(60, std::nan("")), false), "NaN");
    try {
        readNrrd(d / "does-not-exist.nrrd");
        ADD_FAILURE();
    } catch (const IoError& e) {
        EXPECT_NE(std::string(e.what()).find("does-not-exist.nrrd"), std::string::npos);
    }
}
