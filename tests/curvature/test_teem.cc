// SPDX-License-Identifier: Apache-2.0
/// @file tests/curvature/test_teem.cc
/// @brief Cross-check against Kindlmann's Teem (`teem-gprobe`, Debian teem-apps): the same
/// NRRD, the same world points, the same kernels; every item agrees to 1e-5 relative.
///
/// Teem's sign: G = -P H P/|g| always (the inside is "higher"), so its k1, k2, mean, ... equal
/// ours with Inside::Higher; with Inside::Lower ours are k1 = -k2_teem, k2 = -k1_teem,
/// mean = -mc_teem. teem-gprobe is installed by the test setup (scripts/install-deps): if it is
/// missing this test FAILS rather than skips.
#include <gtest/gtest.h>
#include <unistd.h>

#include <Eigen/Geometry>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <random>

#include "curvature/fields.h"
#include "curvature/kernel.h"
#include "curvature/measure.h"
#include "curvature/volume_io.h"
#include "tests/support/process.h"

namespace fs = std::filesystem;
using namespace curvflow;
using namespace curvflow::curvature;

namespace {

fs::path teemDir() {
    static const fs::path d = [] {
        const fs::path p = fs::temp_directory_path() / ("curvflow-test-teem-" + std::to_string(::getpid()));
        fs::remove_all(p);
        fs::create_directories(p);
        return p;
    }();
    return d;
}

struct TeemSet {
    std::string ours, k00, k11, k22;
};

/// Every named set whose three kernels Teem has (teemKernelSpec), which must include the
/// paper's sets.
const std::vector<TeemSet>& teemSets() {
    static const std::vector<TeemSet> sets = [] {
        std::vector<TeemSet> out;
        std::vector<std::string> names = namedFilterSets();
        names.push_back("bc:1/3,1/3/bc:1/3,1/3:d1/bc:1/3,1/3:d2");  // Teem: cubic:B,C
        for (const std::string& name : names) {
            const FilterSet fs = FilterSet::fromSpec(name);
            TeemSet t{name, teemKernelSpec(fs.value), teemKernelSpec(fs.d1), teemKernelSpec(fs.d2)};
            if (!t.k00.empty() && !t.k11.empty() && !t.k22.empty()) out.push_back(t);
        }
        return out;
    }();
    return sets;
}

/// Run teem-gprobe for one item at the points; the answers, item components fastest.
std::vector<double> gprobe(const fs::path& volume, const fs::path& points, const TeemSet& set,
                           const std::string& item) {
    const fs::path out = teemDir() / ("out-" + item + ".nrrd");
    fs::remove(out);
    const std::string cmd = "teem-gprobe -i '" + volume.string() + "' -k scalar -q " + item +
                            " -k00 '" + set.k00 + "' -k11 '" + set.k11 + "' -k22 '" + set.k22 +
                            "' -pi '" + points.string() + "' -t double -v 0 -o '" + out.string() + "'";
    const test::ProcessResult r = test::runCommand(cmd);
    EXPECT_EQ(r.exitCode, 0) << cmd << "\n" << r.err;
    if (r.exitCode != 0 || !fs::exists(out)) return {};
    return readNrrdArray(out).data;
}

/// Compare: |ours - teem| <= tol * max(|teem|, 1e-2 * max |teem| over the points) (the floor
/// keeps components that are zero up to discretisation noise from dividing by ~0).
void compare(const std::string& what, const std::vector<double>& ours,
             const std::vector<double>& teem, double tol) {
    ASSERT_EQ(ours.size(), teem.size()) << what;
    double scale = 0;
    for (double t : teem) scale = std::max(scale, std::abs(t));
    double worst = 0;
    std::size_t worstAt = 0;
    for (std::size_t i = 0; i < ours.size(); ++i) {
        const double rel = std::abs(ours[i] - teem[i]) / std::max(std::abs(teem[i]), 1e-2 * scale);
        if (rel > worst) {
            worst = rel;
            worstAt = i;
        }
    }
    EXPECT_LE(worst, tol) << what << ": worst relative difference " << worst << " at component "
                          << worstAt << " (ours " << ours[worstAt] << ", teem " << teem[worstAt]
                          << ")";
}

TEST(Teem, ThePapersSetsHaveTeemEquivalents) {
    std::map<std::string, std::string> got;
    for (const TeemSet& t : teemSets()) got[t.ours] = t.k00 + "/" + t.k11 + "/" + t.k22;
    EXPECT_EQ(got["bspline3"], "bspln3/bspln3d/bspln3dd");
    EXPECT_EQ(got["catmull-rom"], "ctmr/ctmrd/ctmrdd");
    EXPECT_EQ(got["ctmr-bspline3"], "ctmr/bspln3d/bspln3dd");
    EXPECT_EQ(got["c4hexic"], "c4hexic/c4hexicd/c4hexicdd");
    EXPECT_EQ(got["moller8"], "tmf:0,3,4/tmf:1,3,4/tmf:2,3,4");
    EXPECT_EQ(got.count("bc:1/3,1/3/bc:1/3,1/3:d1/bc:1/3,1/3:d2"), 1u);
}

void crossCheck(const Field& field, const openvdb::math::Transform& xform,
                const openvdb::CoordBBox& box, const std::string& tag) {
    ASSERT_EQ(test::runCommand("command -v teem-gprobe").exitCode, 0)
        << "teem-gprobe is missing: install Debian teem-apps (scripts/install-deps)";
    const openvdb::FloatGrid::Ptr sampled = sampleField(field, xform, box);
    const fs::path vol = teemDir() / (tag + ".nrrd");
    writeNrrd(vol, *sampled, box);
    const openvdb::FloatGrid::Ptr grid = readNrrd(vol);  // what both programs read

    // points inside the box, 5 voxels from its faces (the widest footprint is 8)
    std::mt19937 rng(9);
    const openvdb::Coord dim = box.dim();
    std::vector<Eigen::Vector3d> pts;
    std::vector<double> flat;
    for (int i = 0; i < 150; ++i) {
        openvdb::Vec3d xi;
        for (int a = 0; a < 3; ++a) {
            xi[a] = std::uniform_real_distribution<double>(5.0, dim[a] - 6.0)(rng);
        }
        const openvdb::Vec3d w = grid->transform().indexToWorld(xi);
        pts.emplace_back(w[0], w[1], w[2]);
        flat.insert(flat.end(), {w[0], w[1], w[2]});
    }
    const fs::path ptsFile = teemDir() / (tag + "-points.nrrd");
    NrrdWriteOptions dbl;
    dbl.type = "double";
    writeNrrdArray(ptsFile, flat, {3, pts.size()}, dbl);

    struct Item {
        std::string teem;
        Measure ours;
    };
    const std::vector<Item> items = {
        {"v", Measure::Value},   {"gv", Measure::Gradient}, {"gm", Measure::GradMag},
        {"h", Measure::Hessian}, {"k1", Measure::K1},       {"k2", Measure::K2},
        {"mc", Measure::Mean},   {"gc", Measure::Gauss},    {"tc", Measure::Total},
        {"fc", Measure::Flowline}, {"si", Measure::ShapeIndex},
    };
    MeasureSet set;
    for (const Item& it : items) set.add(it.ours);
    for (const TeemSet& ts : teemSets()) {
        SCOPED_TRACE(tag + " " + ts.ours);
        const FilterSet fs = FilterSet::fromSpec(ts.ours);
        const std::vector<MeasureValues> higher = measureAtPoints(*grid, fs, set, Inside::Higher, pts);
        const std::vector<MeasureValues> lower = measureAtPoints(*grid, fs, set, Inside::Lower, pts);
        for (const Item& it : items) {
            const std::vector<double> teem = gprobe(vol, ptsFile, ts, it.teem);
            std::vector<double> ours;
            for (const MeasureValues& m : higher) {
                if (it.ours == Measure::Hessian) {
                    const double* h = m.components(Measure::Hessian);  // xx xy xz yy yz zz
                    ours.insert(ours.end(), {h[0], h[1], h[2], h[1], h[3], h[4], h[2], h[4], h[5]});
                } else {
                    const double* c = m.components(it.ours);
                    ours.insert(ours.end(), c, c + componentCount(it.ours));
                    // Teem's shape index has the opposite sign: ours is +1 on convex caps
                    if (it.ours == Measure::ShapeIndex) ours.back() = -ours.back();
                }
            }
            compare(it.teem, ours, teem, 1e-5);
            // the other sign convention: k1 <-> -k2, mean -> -mean, Gaussian and total unchanged
            if (it.ours == Measure::K1 || it.ours == Measure::K2 || it.ours == Measure::Mean) {
                const Measure flip = it.ours == Measure::K1 ? Measure::K2
                                     : it.ours == Measure::K2 ? Measure::K1 : Measure::Mean;
                std::vector<double> neg;
                for (const MeasureValues& m : lower) neg.push_back(-m[flip]);
                compare(it.teem + " (inside lower)", neg, teem, 1e-5);
            }
        }
    }
}

}  // namespace

TEST(Teem, GprobeAgreesOnMarschnerLobb) {
    crossCheck(MarschnerLobb(), *boxTransform(41, Eigen::Vector3d::Constant(-1), Eigen::Vector3d::Constant(1)),
               openvdb::CoordBBox(openvdb::Coord(0), openvdb::Coord(40)), "ml41");
}

TEST(Teem, GprobeAgreesOnARotatedAnisotropicTorus) {
    // the head CT's anisotropy (0.957 x 0.957 x 1.5), rotated, with an offset origin
    const Eigen::Matrix3d A = Eigen::AngleAxisd(0.5, Eigen::Vector3d(1, 1, 0).normalized()).toRotationMatrix() *
                              (Eigen::Vector3d(0.957, 0.957, 1.5) * 0.04).asDiagonal();
    const TorusSdf torus(Eigen::Vector3d(0.1, 0.05, 0.0), Eigen::Vector3d(0.2, 0.1, 1.0), 0.5, 0.25);
    crossCheck(torus, *makeTransform(A, Eigen::Vector3d(-0.9, -0.8, -0.7)),
               openvdb::CoordBBox(openvdb::Coord(0), openvdb::Coord(44, 44, 30)), "torus-aniso");
}
