// SPDX-License-Identifier: Apache-2.0
/// @file tests/curvature/test_volume_formats.cc
/// @brief NIfTI-1 and Inrimage readers: files written byte by byte here from analytic fields
/// (a linear ramp at anisotropic, rotated voxels), read back; values, the index-to-world map
/// (sform, qform quaternion with qfac, pixdim; VX/VY/VZ) and the probe's world gradient of the
/// ramp are checked, and one NIfTI file against the same data as NRRD.
#include <gtest/gtest.h>
#include <unistd.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "curvature/kernel.h"
#include "curvature/probe.h"
#include "curvature/util/error.h"
#include "curvature/volume_formats.h"
#include "curvature/volume_io.h"
#include "tests/support/scanner_files.h"

namespace fs = std::filesystem;
using namespace curvflow;
using namespace curvflow::curvature;
using curvflow::test::gzipString;
using curvflow::test::inrHeader;
using curvflow::test::NiftiSpec;
using curvflow::test::niftiBytes;
using curvflow::test::rawBytes;
using curvflow::test::writeBytes;

namespace {

class VolumeFormats : public ::testing::Test {
protected:
    void SetUp() override {
        openvdb::initialize();
        mDir = fs::temp_directory_path() / ("curvflow-vf-" + std::to_string(::getpid()) + "-" +
                                            ::testing::UnitTest::GetInstance()->current_test_info()->name());
        fs::create_directories(mDir);
    }
    void TearDown() override { fs::remove_all(mDir); }
    fs::path mDir;
};

constexpr int kN[3] = {7, 6, 5};
const Eigen::Vector3d kSlope(0.3, -0.2, 0.7);

/// A rotated, anisotropic map with float-exact entries (NIfTI stores floats).
void rotatedMap(Eigen::Matrix3d& A, Eigen::Vector3d& t) {
    const Eigen::Matrix3d R =
        Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
    A = R * Eigen::Vector3d(0.5, 1.0, 2.0).asDiagonal();
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) A(r, c) = double(float(A(r, c)));
    t = Eigen::Vector3d(3.0, -1.0, 2.5);
}

double ramp(const Eigen::Vector3d& w) { return kSlope.dot(w) + 1.0; }

/// Ramp values at world = A * ijk + t, i fastest.
std::vector<float> rampValues(const Eigen::Matrix3d& A, const Eigen::Vector3d& t) {
    std::vector<float> v;
    for (int k = 0; k < kN[2]; ++k)
        for (int j = 0; j < kN[1]; ++j)
            for (int i = 0; i < kN[0]; ++i) v.push_back(float(ramp(A * Eigen::Vector3d(i, j, k) + t)));
    return v;
}

NiftiSpec sformSpec(const Eigen::Matrix3d& A, const Eigen::Vector3d& t) {
    NiftiSpec s;
    for (int a = 0; a < 3; ++a) s.dim[a + 1] = kN[a];
    s.sformCode = 1;
    s.qformCode = 1;  // the sform must win over this (identity quaternion) qform
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) s.srow[r][c] = float(A(r, c));
        s.srow[r][3] = float(t[r]);
    }
    return s;
}

void expectMap(const openvdb::FloatGrid& g, const Eigen::Matrix3d& A, const Eigen::Vector3d& t,
               double tol) {
    for (const Eigen::Vector3d& ijk : {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 0, 0),
                                      Eigen::Vector3d(0, 1, 0), Eigen::Vector3d(0, 0, 1),
                                      Eigen::Vector3d(2.5, 3, 1.5)}) {
        const openvdb::Vec3d w = g.transform().indexToWorld(openvdb::Vec3d(ijk[0], ijk[1], ijk[2]));
        const Eigen::Vector3d e = A * ijk + t;
        for (int r = 0; r < 3; ++r) EXPECT_NEAR(w[r], e[r], tol) << "index " << ijk.transpose();
    }
}

void expectValues(const openvdb::FloatGrid& g, const std::vector<float>& v) {
    auto acc = g.getConstAccessor();
    std::size_t n = 0;
    for (int k = 0; k < kN[2]; ++k)
        for (int j = 0; j < kN[1]; ++j)
            for (int i = 0; i < kN[0]; ++i) {
                ASSERT_TRUE(acc.isValueOn(openvdb::Coord(i, j, k)));
                ASSERT_EQ(acc.getValue(openvdb::Coord(i, j, k)), v[n++]) << i << " " << j << " " << k;
            }
    EXPECT_EQ(g.activeVoxelCount(), openvdb::Index64(n));
}

/// The probe's world gradient of the ramp at an interior point is the ramp's slope.
void expectWorldGradient(const openvdb::FloatGrid& g, const Eigen::Matrix3d& A,
                         const Eigen::Vector3d& t) {
    ProbeT<4> probe(g, FilterSet::fromSpec("bspline3"));
    const Eigen::Vector3d x = A * Eigen::Vector3d(3.2, 2.6, 2.1) + t;
    const Sample s = probe.atWorld(x, Need::Hessian);
    EXPECT_EQ(s.flags, kProbeOk);
    for (int r = 0; r < 3; ++r) EXPECT_NEAR(s.gradient[r], kSlope[r], 2e-5);
    EXPECT_NEAR(s.value, ramp(x), 1e-4);
    EXPECT_LT(s.hessian.norm(), 1e-4);
}

}  // namespace

TEST_F(VolumeFormats, NiftiRampWithRotatedSform) {
    Eigen::Matrix3d A;
    Eigen::Vector3d t;
    rotatedMap(A, t);
    const std::vector<float> v = rampValues(A, t);
    writeBytes(mDir / "ramp.nii", niftiBytes(sformSpec(A, t), rawBytes(v)));
    const ScannerVolume vol = readNiftiVolume(mDir / "ramp.nii");
    EXPECT_EQ(vol.type, "float32");
    EXPECT_EQ(vol.grid->getName(), "ramp");
    EXPECT_EQ(vol.grid->getGridClass(), openvdb::GRID_FOG_VOLUME);
    expectValues(*vol.grid, v);
    expectMap(*vol.grid, A, t, 1e-6);
    expectWorldGradient(*vol.grid, A, t);
    // gzip gives the same grid
    writeBytes(mDir / "ramp.nii.gz", gzipString(niftiBytes(sformSpec(A, t), rawBytes(v))));
    const ScannerVolume gz = readNiftiVolume(mDir / "ramp.nii.gz");
    EXPECT_EQ(gz.grid->getName(), "ramp");
    expectValues(*gz.grid, v);
    expectMap(*gz.grid, A, t, 1e-6);
}

TEST_F(VolumeFormats, NiftiQformQuaternionWithQfac) {
    NiftiSpec s;
    for (int a = 0; a < 3; ++a) s.dim[a + 1] = kN[a];
    s.qformCode = 1;
    s.quatern[2] = float(std::sin(M_PI / 4));  // 90 degrees about z
    s.pixdim[0] = -1;                           // qfac: the third axis flips
    s.pixdim[1] = 0.5f; s.pixdim[2] = 0.75f; s.pixdim[3] = 1.25f;
    s.qoffset[0] = 1; s.qoffset[1] = 2; s.qoffset[2] = -3;
    Eigen::Matrix3d A;
    A << 0, -0.75, 0,  0.5, 0, 0,  0, 0, -1.25;
    const Eigen::Vector3d t(1, 2, -3);
    const std::vector<float> v = rampValues(A, t);
    writeBytes(mDir / "q.nii", niftiBytes(s, rawBytes(v)));
    const ScannerVolume vol = readNiftiVolume(mDir / "q.nii");
    expectMap(*vol.grid, A, t, 1e-6);
    expectWorldGradient(*vol.grid, A, t);
}

TEST_F(VolumeFormats, NiftiPixdimOnlyAndEveryDatatypeWithScaling) {
    struct Case { int datatype, bitpix; };
    const Eigen::Matrix3d A = Eigen::Vector3d(0.5, 1.5, 2.0).asDiagonal();
    for (const Case& c : {Case{2, 8}, Case{256, 8}, Case{4, 16}, Case{512, 16}, Case{8, 32},
                         Case{768, 32}, Case{16, 32}, Case{64, 64}}) {
        NiftiSpec s;
        for (int a = 0; a < 3; ++a) s.dim[a + 1] = kN[a];
        s.datatype = c.datatype;
        s.bitpix = c.bitpix;
        s.pixdim[1] = 0.5f; s.pixdim[2] = 1.5f; s.pixdim[3] = 2.0f;
        s.sclSlope = 0.5f;
        s.sclInter = -3.0f;
        std::string data;
        std::vector<double> expect;
        for (int k = 0; k < kN[2]; ++k)
            for (int j = 0; j < kN[1]; ++j)
                for (int i = 0; i < kN[0]; ++i) {
                    const int raw = i + 3 * j + 5 * k;  // 0..41 fits every type
                    expect.push_back(raw * 0.5 - 3.0);
                    auto put = [&](auto x) { data += rawBytes(std::vector<decltype(x)>{x}); };
                    switch (c.datatype) {
                        case 2: put(std::uint8_t(raw)); break;
                        case 256: put(std::int8_t(raw)); break;
                        case 4: put(std::int16_t(raw)); break;
                        case 512: put(std::uint16_t(raw)); break;
                        case 8: put(std::int32_t(raw)); break;
                        case 768: put(std::uint32_t(raw)); break;
                        case 16: put(float(raw)); break;
                        default: put(double(raw)); break;
                    }
                }
        writeBytes(mDir / "t.nii", niftiBytes(s, data));
        const ScannerVolume vol = readNiftiVolume(mDir / "t.nii");
        auto acc = vol.grid->getConstAccessor();
        std::size_t n = 0;
        for (int k = 0; k < kN[2]; ++k)
            for (int j = 0; j < kN[1]; ++j)
                for (int i = 0; i < kN[0]; ++i)
                    ASSERT_EQ(acc.getValue(openvdb::Coord(i, j, k)), float(expect[n++]))
                        << "datatype " << c.datatype;
        EXPECT_DOUBLE_EQ(vol.minValue, -3.0);
        EXPECT_DOUBLE_EQ(vol.maxValue, 41 * 0.5 - 3.0);  // raw 6 + 15 + 20
        expectMap(*vol.grid, A, Eigen::Vector3d::Zero(), 1e-12);
    }
}

TEST_F(VolumeFormats, NiftiAgreesWithTheSameDataAsNrrd) {
    Eigen::Matrix3d A;
    Eigen::Vector3d t;
    rotatedMap(A, t);
    const std::vector<float> v = rampValues(A, t);
    writeBytes(mDir / "same.nii", niftiBytes(sformSpec(A, t), rawBytes(v)));
    std::string hdr = "NRRD0004\ntype: float\ndimension: 3\nsizes: 7 6 5\nspace dimension: 3\n"
                      "space directions:";
    char buf[256];
    for (int c = 0; c < 3; ++c) {
        std::snprintf(buf, sizeof buf, " (%.17g,%.17g,%.17g)", A(0, c), A(1, c), A(2, c));
        hdr += buf;
    }
    std::snprintf(buf, sizeof buf, "\nspace origin: (%.17g,%.17g,%.17g)\n", t[0], t[1], t[2]);
    hdr += buf;
    hdr += "endian: little\nencoding: raw\n\n";
    writeBytes(mDir / "same.nrrd", hdr + rawBytes(v));
    const ScannerVolume nii = readNiftiVolume(mDir / "same.nii");
    const NrrdVolume nrrd = readNrrdVolume(mDir / "same.nrrd");
    EXPECT_EQ(nii.grid->background(), nrrd.grid->background());
    EXPECT_EQ(nii.grid->activeVoxelCount(), nrrd.grid->activeVoxelCount());
    auto a = nii.grid->getConstAccessor();
    auto b = nrrd.grid->getConstAccessor();
    for (auto it = nrrd.grid->cbeginValueOn(); it; ++it) {
        ASSERT_EQ(a.getValue(it.getCoord()), b.getValue(it.getCoord()));
    }
    EXPECT_TRUE(nii.grid->transform() == nrrd.grid->transform());
    EXPECT_TRUE(nii.worldFromIndexLinear.isApprox(nrrd.worldFromIndexLinear, 1e-15));
    EXPECT_TRUE(nii.worldOrigin.isApprox(nrrd.worldOrigin, 1e-15));
}

TEST_F(VolumeFormats, InrRampAnisotropicPlainGzipAndBigEndian) {
    const Eigen::Matrix3d A = Eigen::Vector3d(0.5, 1.0, 2.0).asDiagonal();
    const Eigen::Vector3d t = Eigen::Vector3d::Zero();
    const std::vector<float> v = rampValues(A, t);
    const std::vector<std::string> keys = {"XDIM=7", "YDIM=6", "ZDIM=5", "VDIM=1", "TYPE=float",
                                           "PIXSIZE=32 bits", "SCALE=2**0", "CPU=decm",
                                           "VX=0.5", "VY=1", "VZ=2"};
    const std::string h = inrHeader(keys);
    ASSERT_EQ(h.size() % 256, 0u);
    writeBytes(mDir / "ramp.inr", h + rawBytes(v));
    writeBytes(mDir / "ramp.inr.gz", gzipString(h + rawBytes(v)));
    for (const char* name : {"ramp.inr", "ramp.inr.gz"}) {
        const ScannerVolume vol = readInrVolume(mDir / name);
        EXPECT_EQ(vol.grid->getName(), "ramp");
        expectValues(*vol.grid, v);
        expectMap(*vol.grid, A, t, 1e-12);
        expectWorldGradient(*vol.grid, A, t);
    }
    // big-endian signed 16-bit (CPU=sun)
    std::string data;
    std::vector<float> expect;
    for (int k = 0; k < kN[2]; ++k)
        for (int j = 0; j < kN[1]; ++j)
            for (int i = 0; i < kN[0]; ++i) {
                const int x = 100 * i - 70 * j + 3 * k - 200;
                expect.push_back(float(x));
                const auto u = static_cast<std::uint16_t>(static_cast<std::int16_t>(x));
                data += char(u >> 8);
                data += char(u & 0xff);
            }
    writeBytes(mDir / "be.inr", inrHeader({"XDIM=7", "YDIM=6", "ZDIM=5", "TYPE=signed fixed",
                                           "PIXSIZE=16 bits", "CPU=sun"}) + data);
    const ScannerVolume be = readInrVolume(mDir / "be.inr");
    EXPECT_EQ(be.type, "int16");
    expectValues(*be.grid, expect);
}

TEST_F(VolumeFormats, EveryInconsistencyIsATypedIoError) {
    auto expectIoError = [&](const std::string& name, const std::string& bytes,
                             const std::string& words) {
        writeBytes(mDir / name, bytes);
        try {
            if (isNiftiPath(mDir / name)) readNiftiVolume(mDir / name);
            else readInrVolume(mDir / name);
            ADD_FAILURE() << name << ": no error";
        } catch (const IoError& e) {
            const std::string what = e.what();
            EXPECT_NE(what.find(name), std::string::npos) << what;
            EXPECT_NE(what.find(words), std::string::npos) << what;
        }
    };
    NiftiSpec s;
    s.dim[1] = s.dim[2] = s.dim[3] = 2;
    const std::string data(32, '\0');
    expectIoError("short.nii", niftiBytes(s, data).substr(0, 200), "header is truncated");
    std::string notNifti = niftiBytes(s, data);
    notNifti[0] = 'x';
    expectIoError("not.nii", notNifti, "sizeof_hdr");
    NiftiSpec pair = s;
    pair.magic = std::string("ni1\0", 4);
    expectIoError("pair.nii", niftiBytes(pair, data), ".hdr/.img pair");
    NiftiSpec bits = s;
    bits.bitpix = 16;
    expectIoError("bits.nii", niftiBytes(bits, data), "bitpix 16");
    NiftiSpec off = s;
    off.voxOffset = 100;
    expectIoError("off.nii", niftiBytes(off, data), "vox_offset");
    NiftiSpec neg = s;
    neg.dim[2] = -4;
    expectIoError("neg.nii", niftiBytes(neg, data), "dim[2] = -4");
    NiftiSpec four = s;
    four.dim[0] = 4;
    four.dim[4] = 3;
    expectIoError("time.nii", niftiBytes(four, data + data + data), "more than three dimensions");
    NiftiSpec sing = s;
    sing.sformCode = 1;
    sing.srow[2][2] = 0;
    expectIoError("sing.nii", niftiBytes(sing, data), "singular");
    std::string gz = gzipString(niftiBytes(s, data));
    expectIoError("cut.nii.gz", gz.substr(0, gz.size() / 2), "gzip");
    expectIoError("nan.nii", niftiBytes(s, rawBytes(std::vector<float>(8, NAN))), "NaN");

    expectIoError("magic.inr", std::string(256, '#'), "not an Inrimage file");
    expectIoError("tiny.inr", "#INR", "not an Inrimage file");
    expectIoError("noend.inr", "#INRIMAGE-4#{\n" + std::string(242, '\n'), "no '##}'");
    expectIoError("nodim.inr", inrHeader({"YDIM=2", "TYPE=float", "PIXSIZE=32 bits"}), "missing XDIM");
    expectIoError("type.inr", inrHeader({"XDIM=2", "YDIM=2", "TYPE=packed", "PIXSIZE=1 bits"}),
                  "unsupported TYPE='packed'");
    expectIoError("cpu.inr", inrHeader({"XDIM=2", "YDIM=2", "TYPE=float", "PIXSIZE=32 bits",
                                        "CPU=vax"}), "unknown CPU='vax'");
    expectIoError("scale.inr", inrHeader({"XDIM=2", "YDIM=2", "TYPE=float", "PIXSIZE=32 bits",
                                          "SCALE=2**3"}), "SCALE='2**3'");
    expectIoError("huge.inr", inrHeader({"XDIM=100000", "YDIM=100000", "ZDIM=100000",
                                         "TYPE=float", "PIXSIZE=32 bits"}), "too large");
    expectIoError("vx.inr", inrHeader({"XDIM=2", "YDIM=2", "TYPE=float", "PIXSIZE=32 bits",
                                       "VX=0"}) + data, "VX, VY, VZ must be positive");
    expectIoError("missing.inr.gz", "", "not an Inrimage file");
    try {
        readNiftiVolume(mDir / "nowhere.nii");
        ADD_FAILURE();
    } catch (const IoError& e) {
        EXPECT_NE(std::string(e.what()).find("no such file"), std::string::npos);
    }
}
