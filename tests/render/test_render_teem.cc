// SPDX-License-Identifier: Apache-2.0
/// @file tests/render/test_render_teem.cc
/// @brief Pixel comparison with Teem's volume renderer (`teem-miter`, Debian teem-apps): the
/// same Marschner-Lobb 41^3 NRRD, the same B-spline kernels, step, image size, camera and
/// transfer functions (opacity over value, RGB over mean curvature), no shading on either.
/// teem-miter is installed by the setup (scripts/install-deps): if it is missing this test
/// FAILS rather than skips.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <sstream>

#include "curvature/fields.h"
#include "curvature/volume_io.h"
#include "render/image_io.h"
#include "render/render.h"
#include "tests/support/process.h"

namespace curvflow::render {
namespace {

namespace fs = std::filesystem;
using curvature::Measure;

// The transfer functions of `curvflow bench render` (experiments/cli/bench_render.cc).
constexpr int kNodes = 256;
constexpr double kMeanRange = 10.0;
double opacityAt(double v) { return 0.5 * std::max(0.0, 1.0 - std::abs(v - 0.5) / 0.05); }
Eigen::Vector3d colorAt(double m) {
    const double t = std::clamp(m / (2 * kMeanRange), -0.5, 0.5);
    return {0.5 - t, 0.5 + t, 0.5};
}

void writeText(const fs::path& p, const std::string& s) {
    std::ofstream f(p);
    f << s;
    ASSERT_TRUE(f.good()) << p;
}

double toSrgb(double x) {
    x = std::clamp(x, 0.0, 1.0);
    return x <= 0.0031308 ? 12.92 * x : 1.055 * std::pow(x, 1.0 / 2.4) - 0.055;
}

TEST(RenderTeem, MiterImageOfMarschnerLobbMatches) {
    ASSERT_EQ(test::runCommand("command -v teem-miter").exitCode, 0)
        << "teem-miter is missing: install Debian teem-apps (scripts/install-deps)";
    const fs::path dir = fs::temp_directory_path() / ("curvflow-test-miter-" + std::to_string(::getpid()));
    fs::remove_all(dir);
    fs::create_directories(dir);

    auto ml = curvature::sampleFieldOnBox(curvature::MarschnerLobb(), 41, Eigen::Vector3d(-1, -1, -1),
                                          Eigen::Vector3d(1, 1, 1));
    curvature::writeNrrd(dir / "ml41.nrrd", *ml);
    std::ostringstream a, c;
    a << std::setprecision(9) << "NRRD0004\ntype: float\ndimension: 2\nsizes: 1 " << kNodes
      << "\naxis mins: NaN 0\naxis maxs: NaN 1\nlabels: \"A\" \"gage(scalar:v)\"\nencoding: ascii\n\n";
    c << std::setprecision(9) << "NRRD0004\ntype: float\ndimension: 2\nsizes: 3 " << kNodes
      << "\naxis mins: NaN " << -kMeanRange << "\naxis maxs: NaN " << kMeanRange
      << "\nlabels: \"RGB\" \"gage(scalar:mcurv)\"\nencoding: ascii\n\n";
    std::vector<double> ta, tc;
    for (int i = 0; i < kNodes; ++i) {
        ta.push_back(opacityAt(double(i) / (kNodes - 1)));
        const Eigen::Vector3d col = colorAt(-kMeanRange + 2 * kMeanRange * double(i) / (kNodes - 1));
        for (int k = 0; k < 3; ++k) tc.push_back(col[k]);
        a << ta.back() << "\n";
        c << col[0] << " " << col[1] << " " << col[2] << "\n";
    }
    writeText(dir / "txf-a.nrrd", a.str());
    writeText(dir / "txf-rgb.nrrd", c.str());

    const int W = 128, H = 128;
    const double step = 0.01;  // world: 0.2 voxel
    const Eigen::Vector3d eye(4.0, 3.0, 2.5);
    std::ostringstream cmd;
    cmd << "cd '" << dir.string() << "' && teem-miter -i ml41.nrrd -txf txf-a.nrrd txf-rgb.nrrd"
        << " -fr 4 3 2.5 -at 0 0 0 -up 0 0 1 -dn -2 -di 0 -df 2 -ar -fv 30 -is " << W << " " << H
        << " -k00 cubic:1,0 -k11 cubicd:1,0 -k22 cubicdd:1,0 -side 1 -ss none -ads 1 0 0 -step " << step
        << " -ref " << step << " -n1 0.99 -nt 1 -o teem.nrrd";
    const test::ProcessResult r = test::runCommand(cmd.str());
    ASSERT_EQ(r.exitCode, 0) << cmd.str() << "\n" << r.err;
    const curvature::NrrdArray teem = curvature::readNrrdArray(dir / "teem.nrrd");
    ASSERT_EQ(teem.header.sizes.size(), 3u);
    ASSERT_EQ(teem.header.sizes[1], std::size_t(W));
    ASSERT_EQ(teem.header.sizes[2], std::size_t(H));
    const std::size_t nc = teem.header.sizes[0];  // R G B A (and Teem's depth)
    ASSERT_GE(nc, 4u);

    RenderSettings s;
    s.camera = Camera::perspective(eye, Eigen::Vector3d::Zero(), {0, 0, 1}, 30.0, {W, H});
    s.mode = Mode::Volume;
    s.filters = curvature::FilterSet::fromSpec("bspline3");
    s.inside = curvature::Inside::Higher;  // Teem's -side 1
    s.shading = Shading::None;
    Stage cs;
    cs.table = Table::make1D({Measure::Mean, -kMeanRange, kMeanRange}, kNodes, 3, tc);
    s.transfer.addColor(cs);
    Stage os;
    os.kind = Stage::Kind::OpacityTable;
    os.table = Table::make1D({Measure::Value, 0.0, 1.0}, kNodes, 1, ta);
    s.transfer.addOpacity(os);
    s.stepVoxels = step / 0.05;
    s.refStepVoxels = s.stepVoxels;
    s.refineVoxels = std::min(1e-3, s.stepVoxels);
    s.opacityCutoff = 0.99;
    s.aovs = {"depth"};
    const Image ours = render(*ml, s);

    // Teem's image rows run bottom to top (its V axis points up): flip to our raster.
    Image theirs(W, H, {"R", "G", "B", "A"});
    for (int y = 0; y < H; ++y) {
        for (int x = 0; x < W; ++x) {
            for (int k = 0; k < 4; ++k) {
                theirs.at(k, x, y) = float(teem.data[(std::size_t(H - 1 - y) * W + x) * nc + k]);
            }
        }
    }
    if (const char* d = std::getenv("CURVFLOW_TEST_IMAGES")) {
        writePng(fs::path(d) / "miter_curvflow.png", ours, Eigen::Vector3d::Zero());
        writePng(fs::path(d) / "miter_teem.png", theirs, Eigen::Vector3d::Zero());
        writeExr(fs::path(d) / "miter_curvflow.exr", ours, {});
    }
    // Near the side faces of the volume the two differ by design: Teem's gage clamps the
    // kernel support at the border (edge values bleed out), ours makes a sample whose support
    // leaves the active voxels transparent. So a pixel is compared when the point its colour
    // comes from (our opacity-weighted depth AOV) lies at least 3 voxels inside the side faces,
    // or when neither image covers it.
    const std::vector<float>& depth = ours.channel("depth");
    auto awayFromFaces = [&](int x, int y) {
        if (ours.at(3, x, y) <= 0.0f) return theirs.at(3, x, y) <= 0.0f;
        const Eigen::Vector3d p = s.camera.pixelRay(x, y).at(depth[y * W + x]);
        return std::abs(p.x()) <= 0.85 && std::abs(p.y()) <= 0.85;
    };
    // Statistics over the compared pixels that either image covers (background agrees
    // trivially): mean |difference| of sRGB-encoded R, G, B in [0, 1], and the fractions of
    // pixels whose worst channel differs by at most 2/255 and 8/255.
    double sumAbs = 0.0, sumAlpha = 0.0;
    int covered = 0, within2 = 0, within8 = 0, excluded = 0;
    for (int y = 0; y < H; ++y) {
        for (int x = 0; x < W; ++x) {
            if (!awayFromFaces(x, y)) {
                ++excluded;
                continue;
            }
            if (ours.at(3, x, y) <= 0.0f && theirs.at(3, x, y) <= 0.0f) continue;
            ++covered;
            double worst = 0.0;
            for (int k = 0; k < 3; ++k) {
                const double d = std::abs(toSrgb(ours.at(k, x, y)) - toSrgb(theirs.at(k, x, y)));
                sumAbs += d;
                worst = std::max(worst, d);
            }
            sumAlpha += std::abs(ours.at(3, x, y) - theirs.at(3, x, y));
            within2 += worst <= 2.0 / 255.0;
            within8 += worst <= 8.0 / 255.0;
        }
    }
    ASSERT_GT(covered, 0);
    const double meanAbs = sumAbs / (3.0 * covered), meanAlpha = sumAlpha / covered;
    const double frac2 = double(within2) / covered, frac8 = double(within8) / covered;
    std::printf("miter vs curvflow %dx%d: %d covered pixels compared (%d near the side faces "
                "excluded): mean |d sRGB| %.4f (%.2f/255), mean |d alpha| %.4f, within 2/255: "
                "%.1f %%, within 8/255: %.1f %%\n",
                W, H, covered, excluded, meanAbs, meanAbs * 255, meanAlpha, 100 * frac2,
                100 * frac8);
    EXPECT_GT(covered, W * H / 8);
    EXPECT_LT(meanAbs, 2.0 / 255.0);  // measured 1.04/255
    EXPECT_GT(frac2, 0.5);   // measured 61.9 %
    EXPECT_GT(frac8, 0.95);  // measured 98.4 %
    fs::remove_all(dir);
}

}  // namespace
}  // namespace curvflow::render
