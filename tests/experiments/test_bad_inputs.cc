// SPDX-License-Identifier: Apache-2.0
/// @file tests/experiments/test_bad_inputs.cc
/// @brief The bad-input matrix (issue 8): every malformed or hostile input, fed to the real
/// program through a real subcommand, ends with a non-zero exit code (1 usage/config, 2
/// failure), exactly one line on stderr naming the file (or option) and the problem, and no
/// file left in the output folder. The bad files are written here, byte by byte.
#include <gtest/gtest.h>
#include <openvdb/io/File.h>
#include <openvdb/openvdb.h>
#include <openvdb/tools/LevelSetSphere.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include "curvature/util/atomic_file.h"
#include "tests/support/process.h"
#include "tests/support/scanner_files.h"

namespace fs = std::filesystem;
using curvflow::test::gzipString;
using curvflow::test::inrHeader;
using curvflow::test::NiftiSpec;
using curvflow::test::niftiBytes;
using curvflow::test::ProcessResult;
using curvflow::test::rawBytes;
using curvflow::test::runCommand;
using curvflow::test::runCurvflow;
using curvflow::test::writeBytes;

namespace {

class BadInput : public ::testing::Test {
protected:
    void SetUp() override {
        openvdb::initialize();
        const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
        mDir = fs::temp_directory_path() /
               ("curvflow-bad-" + std::to_string(::getpid()) + "-" + info->name());
        fs::remove_all(mDir);
        fs::create_directories(mDir);
        mOut = mDir / "out";
        fs::create_directories(mOut);
        writeBytes(mDir / "pts.csv", "x,y,z\n0.1,0.2,0.3\n1,1,1\n");
    }
    void TearDown() override { fs::remove_all(mDir); }

    fs::path file(const std::string& name) const { return mDir / name; }
    std::string q(const fs::path& p) const { return "'" + p.string() + "'"; }

    /// `curvflow probe` on `input`, output into the output folder.
    ProcessResult probe(const fs::path& input, const std::string& extra = "") const {
        return runCurvflow("--quiet probe --input " + q(input) + " --points " +
                           q(mDir / "pts.csv") + " --inside lower --out " + q(mOut / "k.csv") +
                           " " + extra);
    }

    /// Every file left anywhere under the output folder.
    std::vector<std::string> outputFiles() const {
        std::vector<std::string> files;
        if (!fs::exists(mOut)) return files;
        for (const auto& e : fs::recursive_directory_iterator(mOut)) {
            if (!e.is_directory()) files.push_back(e.path().string());
        }
        return files;
    }

    /// The contract: exit code `code`, exactly one stderr line "curvflow: error: ..." that
    /// contains every one of `words`, nothing in the output folder.
    void expectCleanFailure(const ProcessResult& r, int code,
                            const std::vector<std::string>& words) const {
        EXPECT_EQ(r.exitCode, code) << r.err;
        EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
        ASSERT_FALSE(r.err.empty());
        EXPECT_EQ(r.err.back(), '\n');
        EXPECT_EQ(r.err.rfind("curvflow: error: ", 0), 0u) << r.err;
        for (const std::string& w : words) EXPECT_NE(r.err.find(w), std::string::npos) << "missing '" << w << "' in: " << r.err;
        EXPECT_EQ(r.err.find("bad_alloc"), std::string::npos) << r.err;
        EXPECT_EQ(r.err.find("stol"), std::string::npos) << r.err;
        const std::vector<std::string> left = outputFiles();
        EXPECT_TRUE(left.empty()) << "left behind: " << left.front();
    }

    static std::string nrrdHeader(const std::string& sizes, const std::string& type = "float",
                                  const std::string& encoding = "raw") {
        return "NRRD0004\ntype: " + type + "\ndimension: 3\nsizes: " + sizes +
               "\nendian: little\nencoding: " + encoding + "\n";
    }

    /// A small float NRRD of n^3 values v(i, j, k).
    template <class F>
    void writeNrrd(const fs::path& p, int n, F v) const {
        std::vector<float> data;
        for (int k = 0; k < n; ++k)
            for (int j = 0; j < n; ++j)
                for (int i = 0; i < n; ++i) data.push_back(static_cast<float>(v(i, j, k)));
        const std::string s = std::to_string(n);
        writeBytes(p, nrrdHeader(s + " " + s + " " + s) + "\n" + rawBytes(data));
    }

    static void writeVdb(const fs::path& p, const openvdb::GridPtrVec& grids) {
        openvdb::io::File f(p.string());
        f.write(grids);
        f.close();
    }

    static openvdb::FloatGrid::Ptr sphere() {
        auto g = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(1.0f, openvdb::Vec3f(0),
                                                                          0.1f, 3.0f);
        g->setName("surface");
        return g;
    }

    fs::path mDir, mOut;
};

const std::string kTriangle = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n";

}  // namespace

// ---- OpenVDB ----

TEST_F(BadInput, TruncatedVdb) {
    writeVdb(file("whole.vdb"), {sphere()});
    const std::string bytes = curvflow::readFile(file("whole.vdb"));
    writeBytes(file("cut.vdb"), bytes.substr(0, bytes.size() / 2));
    expectCleanFailure(probe(file("cut.vdb")), 2, {"cut.vdb", "corrupt OpenVDB file"});
}

TEST_F(BadInput, CorruptVdb) {
    std::string junk(600, '\0');
    for (std::size_t i = 0; i < junk.size(); ++i) junk[i] = static_cast<char>((i * 2654435761u) >> 13);
    writeBytes(file("junk.vdb"), junk);
    expectCleanFailure(probe(file("junk.vdb")), 2, {"junk.vdb", "not a readable OpenVDB file"});
}

TEST_F(BadInput, MissingGridName) {
    writeVdb(file("s.vdb"), {sphere()});
    expectCleanFailure(probe(file("s.vdb"), "--grid nope"), 1,
                       {"s.vdb", "no float grid named 'nope'", "'surface'"});
}

TEST_F(BadInput, EmptyGrid) {
    auto g = openvdb::FloatGrid::create(3.0f);
    g->setName("nothing");
    writeVdb(file("empty.vdb"), {g});
    expectCleanFailure(probe(file("empty.vdb")), 1, {"empty.vdb", "no active voxels"});
}

TEST_F(BadInput, NonAffineTransform) {
    auto g = sphere();
    g->setTransform(openvdb::math::Transform::createFrustumTransform(
        openvdb::BBoxd(openvdb::Vec3d(-20), openvdb::Vec3d(20)), 0.5, 2.0, 0.1));
    writeVdb(file("frustum.vdb"), {g});
    expectCleanFailure(probe(file("frustum.vdb")), 1, {"frustum.vdb", "non-affine transform"});
}

TEST_F(BadInput, NanAndInfVoxelsInVdb) {
    auto g = sphere();
    g->tree().setValue(openvdb::Coord(0, 0, 10), std::numeric_limits<float>::quiet_NaN());
    g->tree().setValue(openvdb::Coord(0, 10, 0), std::numeric_limits<float>::infinity());
    writeVdb(file("nan.vdb"), {g});
    expectCleanFailure(probe(file("nan.vdb")), 2, {"nan.vdb", "2 NaN or infinite values"});
}

TEST_F(BadInput, FogVolumeWhereALevelSetIsNeeded) {
    // the documented conversion is --iso V --inside lower|higher; without it, a clear error
    auto fog = openvdb::FloatGrid::create(0.0f);
    fog->setName("density");
    fog->setGridClass(openvdb::GRID_FOG_VOLUME);
    for (int i = 0; i < 8; ++i) fog->tree().setValue(openvdb::Coord(i, 0, 0), 1.0f);
    writeVdb(file("fog.vdb"), {fog});
    expectCleanFailure(runCurvflow("--quiet smooth --input " + q(file("fog.vdb")) +
                                   " --method mcf --iterations 1 --out " + q(mOut / "run")),
                       1, {"fog.vdb", "scalar volume", "--iso"});
}

// ---- NRRD ----

TEST_F(BadInput, NrrdBadHeader) {
    writeBytes(file("bad.nrrd"), "NRRD0004\ntype float\ndimension: 3\n\n");
    expectCleanFailure(probe(file("bad.nrrd")), 2, {"bad.nrrd", "malformed header line"});
    writeBytes(file("magic.nrrd"), "NRRX0004\ntype: float\n\n");
    expectCleanFailure(probe(file("magic.nrrd")), 2, {"magic.nrrd", "not a NRRD file"});
    writeBytes(file("empty.nrrd"), "NRRD0004\ntype: float\ndimension: 3\nsizes: 2 2 2\n"
                                   "endian: little\nline skip:\n\n");
    expectCleanFailure(probe(file("empty.nrrd")), 2, {"empty.nrrd", "line skip"});
}

TEST_F(BadInput, NrrdSizesDisagreeWithTheData) {
    writeBytes(file("short.nrrd"), nrrdHeader("8 8 8") + "\n" + std::string(100, '\0'));
    expectCleanFailure(probe(file("short.nrrd")), 2, {"short.nrrd", "512 values", "100 bytes"});
    writeBytes(file("dims.nrrd"), "NRRD0004\ntype: float\ndimension: 3\nsizes: 8 8\n"
                                  "endian: little\n\n");
    expectCleanFailure(probe(file("dims.nrrd")), 2, {"dims.nrrd", "dimension 3 but 2 sizes"});
}

TEST_F(BadInput, NrrdUnsupportedType) {
    writeBytes(file("block.nrrd"), nrrdHeader("2 2 2", "block") + "\n" + std::string(8, 'x'));
    expectCleanFailure(probe(file("block.nrrd")), 2, {"block.nrrd", "unsupported type 'block'"});
}

TEST_F(BadInput, NrrdBrokenGzip) {
    std::string gz = gzipString(std::string(4 * 64, '\1'));
    writeBytes(file("cut.nrrd"), nrrdHeader("4 4 4", "float", "gzip") + "\n" + gz.substr(0, gz.size() / 2));
    expectCleanFailure(probe(file("cut.nrrd")), 2, {"cut.nrrd", "gzip"});
    writeBytes(file("junk.nrrd"), nrrdHeader("4 4 4", "float", "gzip") + "\nnot gzip at all");
    expectCleanFailure(probe(file("junk.nrrd")), 2, {"junk.nrrd", "gzip data is corrupt"});
}

TEST_F(BadInput, NrrdMissingDetachedFile) {
    writeBytes(file("head.nhdr"), nrrdHeader("4 4 4") + "data file: head.raw\n");
    expectCleanFailure(probe(file("head.nhdr")), 2, {"head.nhdr", "head.raw", "missing"});
    // a data file that is a device, not a file: refused rather than read forever
    writeBytes(file("dev.nhdr"), nrrdHeader("4 4 4") + "data file: /dev/zero\n");
    expectCleanFailure(probe(file("dev.nhdr")), 2, {"dev.nhdr", "/dev/zero", "not a regular file"});
    // a numbered-file range of 10^9 files: refused before generating the names
    writeBytes(file("many.nhdr"), nrrdHeader("4 4 4") + "data file: s%03d.raw 1 999999999 1\n");
    expectCleanFailure(probe(file("many.nhdr")), 2, {"many.nhdr", "files for 64 values"});
    writeBytes(file("fmt.nhdr"), nrrdHeader("4 4 4") + "data file: s%s.raw 1 2 1\n");
    expectCleanFailure(probe(file("fmt.nhdr")), 2, {"fmt.nhdr", "integer conversion"});
}

TEST_F(BadInput, NrrdAbsurdGridSizeIsRefusedBeforeAllocating) {
    writeBytes(file("huge.nrrd"), nrrdHeader("100000 100000 100000") + "\n" + std::string(64, '\0'));
    expectCleanFailure(probe(file("huge.nrrd")), 2, {"huge.nrrd", "too large"});
    // within the cap but far more than the data holds (gzip included): no allocation either
    writeBytes(file("lie.nrrd"), nrrdHeader("1024 1024 1024", "float", "gzip") + "\n" +
                                     gzipString(std::string(64, '\0')));
    expectCleanFailure(probe(file("lie.nrrd")), 2, {"lie.nrrd", "the header claims 1073741824 values"});
}

TEST_F(BadInput, NanAndInfVoxelsInNrrd) {
    writeNrrd(file("nan.nrrd"), 6, [](int i, int j, int k) {
        return i == 3 && j == 3 && k == 3 ? std::numeric_limits<double>::quiet_NaN() : 1.0;
    });
    expectCleanFailure(probe(file("nan.nrrd")), 2, {"nan.nrrd", "NaN or infinity"});
    writeNrrd(file("inf.nrrd"), 6, [](int i, int, int) {
        return i == 2 ? std::numeric_limits<double>::infinity() : 1.0;
    });
    expectCleanFailure(probe(file("inf.nrrd")), 2, {"inf.nrrd", "NaN or infinity"});
}

TEST_F(BadInput, ZeroGradientEverywhere) {
    // a constant volume: probing is well defined (every point flagged "small gradient",
    // curvatures written as 0, no NaN); asking for its isosurface is a clear error
    writeNrrd(file("flat.nrrd"), 12, [](int, int, int) { return 5.0; });
    writeBytes(mDir / "pts.csv", "x,y,z\n5,5,5\n6,5.5,6.25\n");
    const ProcessResult ok = probe(file("flat.nrrd"), "--measures value,k1,k2,normal");
    ASSERT_EQ(ok.exitCode, 0) << ok.err;
    const std::string csv = curvflow::readFile(mOut / "k.csv");
    EXPECT_EQ(csv.find("nan"), std::string::npos) << csv;
    EXPECT_EQ(csv.find("-nan"), std::string::npos) << csv;
    std::size_t rows = 0;
    for (std::size_t p = csv.find('\n'); p != std::string::npos && p + 1 < csv.size();
         p = csv.find('\n', p + 1)) {
        const std::size_t e = csv.find('\n', p + 1);
        const std::string row = csv.substr(p + 1, e - p - 1);
        EXPECT_EQ(row.substr(row.rfind(',') + 1), "2") << row;  // flag: small gradient
        ++rows;
    }
    EXPECT_EQ(rows, 2u);
    fs::remove_all(mOut);
    fs::create_directories(mOut);
    expectCleanFailure(runCurvflow("--quiet smooth --input " + q(file("flat.nrrd")) +
                                   " --iso 3 --inside higher --method mcf --iterations 1 --out " +
                                   q(mOut / "run")),
                       1, {"flat", "crosses the isovalue 3"});
}

// ---- meshes ----

TEST_F(BadInput, MeshIndicesOutOfRange) {
    writeBytes(file("range.obj"), kTriangle + "f 1 2 9\n");
    expectCleanFailure(probe(file("range.obj")), 2, {"range.obj", "face index 8 out of range"});
    writeBytes(file("word.obj"), kTriangle + "f 1 2 x\n");
    expectCleanFailure(probe(file("word.obj")), 2, {"word.obj", "face index 'x'"});
    writeBytes(file("range.off"), "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 5\n");
    expectCleanFailure(probe(file("range.off")), 2, {"range.off", "face index 5 out of range"});
    writeBytes(file("corners.off"), "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n999999999999 0 1 2\n");
    expectCleanFailure(probe(file("corners.off")), 2, {"corners.off", "corners"});
    writeBytes(file("range.ply"),
               "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
               "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
               "end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n");
    expectCleanFailure(probe(file("range.ply")), 2, {"range.ply", "face index 7 out of range"});
}

TEST_F(BadInput, MeshNanCoordinates) {
    writeBytes(file("nan.obj"), "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n");
    expectCleanFailure(probe(file("nan.obj")), 2, {"nan.obj", "bad vertex line"});
    writeBytes(file("big.obj"), "v 0 0 0\nv 1e39 0 0\nv 0 1 0\nf 1 2 3\n");
    expectCleanFailure(probe(file("big.obj")), 2, {"big.obj", "vertex 1 is not finite"});
    // binary PLY with a NaN float
    std::string ply = "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
                      "property float y\nproperty float z\nelement face 1\n"
                      "property list uchar int vertex_indices\nend_header\n";
    const std::vector<float> xyz = {0, 0, 0, 1, std::numeric_limits<float>::quiet_NaN(), 0, 0, 1, 0};
    ply += rawBytes(xyz) + std::string(1, '\3') + rawBytes(std::vector<std::int32_t>{0, 1, 2});
    writeBytes(file("nan.ply"), ply);
    expectCleanFailure(probe(file("nan.ply")), 2, {"nan.ply", "vertex 1 is not finite"});
}

TEST_F(BadInput, MeshWithoutFaces) {
    writeBytes(file("points.obj"), kTriangle);
    expectCleanFailure(probe(file("points.obj")), 2, {"points.obj", "no faces"});
    writeBytes(file("none.off"), "OFF\n3 0 0\n0 0 0\n1 0 0\n0 1 0\n");
    expectCleanFailure(probe(file("none.off")), 2, {"none.off", "face count 0"});
    writeBytes(file("none.ply"),
               "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
               "property float z\nelement face 0\nend_header\n0 0 0\n1 0 0\n0 1 0\n");
    expectCleanFailure(probe(file("none.ply")), 2, {"none.ply", "without vertices or faces"});
    // the crease experiment takes the same path and leaves its output folder empty
    expectCleanFailure(runCurvflow("--quiet experiment crease --input " + q(file("points.obj")) +
                                   " --iterations 1 --no-movie --out " + q(mOut / "crease")),
                       2, {"points.obj", "no faces"});
}

// ---- NIfTI / INR ----

TEST_F(BadInput, NiftiWrongSizes) {
    NiftiSpec s;
    s.dim[1] = s.dim[2] = s.dim[3] = 8;
    writeBytes(file("short.nii"), niftiBytes(s, std::string(1000, '\0')));
    expectCleanFailure(probe(file("short.nii")), 2, {"short.nii", "truncated", "2048"});
    s.dim[0] = 5;
    s.dim[5] = 3;  // a vector image
    writeBytes(file("vec.nii"), niftiBytes(s, std::string(4 * 512 * 3, '\0')));
    expectCleanFailure(probe(file("vec.nii")), 2, {"vec.nii", "more than one component"});
    NiftiSpec t;
    t.dim[1] = t.dim[2] = t.dim[3] = 30000;
    writeBytes(file("huge.nii.gz"), gzipString(niftiBytes(t, std::string(64, '\0'))));
    expectCleanFailure(probe(file("huge.nii.gz")), 2, {"huge.nii.gz", "too large"});
    NiftiSpec u;
    u.dim[1] = u.dim[2] = u.dim[3] = 2;
    u.datatype = 128;  // RGB
    u.bitpix = 24;
    writeBytes(file("rgb.nii"), niftiBytes(u, std::string(24, '\0')));
    expectCleanFailure(probe(file("rgb.nii")), 2, {"rgb.nii", "unsupported datatype 128"});
}

TEST_F(BadInput, InrWrongSizes) {
    writeBytes(file("short.inr"),
               inrHeader({"XDIM=8", "YDIM=8", "ZDIM=8", "VDIM=1", "TYPE=float", "PIXSIZE=32 bits",
                          "SCALE=2**0", "CPU=decm", "VX=1", "VY=1", "VZ=1"}) +
                   std::string(100, '\0'));
    expectCleanFailure(probe(file("short.inr")), 2, {"short.inr", "truncated", "2048"});
    writeBytes(file("vec.inr.gz"),
               gzipString(inrHeader({"XDIM=2", "YDIM=2", "ZDIM=2", "VDIM=3", "TYPE=float",
                                     "PIXSIZE=32 bits", "CPU=decm"}) +
                          std::string(96, '\0')));
    expectCleanFailure(probe(file("vec.inr.gz")), 2, {"vec.inr.gz", "VDIM=3"});
}

// ---- sizes, folders, writes ----

TEST_F(BadInput, AbsurdImageSizeIsRefused) {
    expectCleanFailure(runCurvflow("--quiet render --input scene:sphere,voxels=16 --size 100000x100000 "
                                   "--out " + q(mOut / "f.exr")),
                       1, {"--size", "100000x100000"});
}

TEST_F(BadInput, UnwritableOutputFolder) {
    // a folder that cannot be created (a regular file stands in its path): even root fails
    writeBytes(mOut / "blocker", "");
    const ProcessResult r = runCurvflow("--quiet probe --input scene:sphere,voxels=16 --points " +
                                        q(mDir / "pts.csv") + " --inside lower --out " +
                                        q(mOut / "blocker" / "sub" / "k.csv"));
    fs::remove(mOut / "blocker");
    expectCleanFailure(r, 2, {"blocker"});
}

TEST_F(BadInput, FailingWriteLeavesNoPartialFile) {
    // RLIMIT_FSIZE of 4 KiB with SIGXFSZ ignored: every write past it fails with EFBIG
    const ProcessResult r = runCommand(
        "sh -c \"trap '' XFSZ; ulimit -f 4; exec " + curvflow::test::curvflowBinary() +
        " --quiet render --input scene:sphere,voxels=16 --size 96x96 --preset total --out " +
        q(mOut / "f.exr") + " --png " + q(mOut / "f.png") + "\"");
    expectCleanFailure(r, 2, {"f."});
}
