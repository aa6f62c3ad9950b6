// SPDX-License-Identifier: Apache-2.0
/// @file tests/experiments/test_fuzz_regressions.cc
/// @brief Replays every fuzz seed (fuzz/corpus/<target>/) and every input a fuzzer once
/// crashed on (fuzz/regressions/<target>/) through the same reader its fuzz target drives:
/// each must either succeed or throw a typed curvflow error (ConfigError / IoError), never
/// anything else. (Here, not in tests/curvature, because the mesh and transfer readers live in
/// levelset/ and render/.)
#include <gtest/gtest.h>
#include <openvdb/openvdb.h>

#include <filesystem>
#include <functional>
#include <map>
#include <sstream>
#include <string>

#include "curvature/util/atomic_file.h"
#include "curvature/util/error.h"
#include "curvature/volume_formats.h"
#include "curvature/volume_io.h"
#include "levelset/scenes.h"
#include "render/transfer.h"

namespace fs = std::filesystem;
using namespace curvflow;

namespace {

using Reader = std::function<void(const fs::path&)>;

const std::map<std::string, Reader>& readers() {
    static const std::map<std::string, Reader> r = {
        {"nrrd", [](const fs::path& p) { curvature::readNrrdVolume(p); }},
        {"nifti", [](const fs::path& p) { curvature::readNiftiVolume(p); }},
        {"inr", [](const fs::path& p) { curvature::readInrVolume(p); }},
        {"mesh",
         [](const fs::path& p) {
             const std::string bytes = readFile(p);
             std::string format = "obj";
             if (bytes.rfind("ply", 0) == 0) format = "ply";
             else if (bytes.rfind("OFF", 0) == 0) format = "off";
             std::istringstream in(bytes);
             levelset::readMesh(in, format, p.string());
         }},
        {"transfer",
         [](const fs::path& p) {
             render::TransferFunction tf = render::TransferFunction::fromJson(readFile(p));
             tf.prepare(0.1, 0.05, 0.1);
             (void)tf.color(curvature::MeasureValues{});
             (void)tf.opacity(curvature::MeasureValues{});
         }},
    };
    return r;
}

/// Replay every file under fuzz/<kind>/<target>/; returns {files, successes}.
std::pair<int, int> replay(const std::string& kind) {
    int files = 0, ok = 0;
    for (const auto& [target, read] : readers()) {
        const fs::path dir = fs::path(CURVFLOW_SOURCE_DIR) / "fuzz" / kind / target;
        if (!fs::is_directory(dir)) continue;
        for (const auto& e : fs::directory_iterator(dir)) {
            if (!e.is_regular_file()) continue;
            ++files;
            try {
                read(e.path());
                ++ok;
            } catch (const ConfigError&) {
            } catch (const IoError&) {
            } catch (const std::exception& x) {
                ADD_FAILURE() << e.path() << ": untyped exception: " << x.what();
            }
        }
    }
    return {files, ok};
}

}  // namespace

TEST(FuzzRegressions, EverySeedIsReadOrRefusedWithATypedError) {
    openvdb::initialize();
    const auto [files, ok] = replay("corpus");
    EXPECT_GE(files, 20);
    EXPECT_GE(ok, 14);  // the valid seeds read (a few are near-valid on purpose)
}

TEST(FuzzRegressions, EveryCrashInputIsNowATypedErrorOrARead) {
    openvdb::initialize();
    const auto [files, ok] = replay("regressions");
    (void)ok;
    EXPECT_GE(files, 2);  // nifti: nearly-singular-sform, tiny-scale-qform
}
