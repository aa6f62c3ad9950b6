// SPDX-License-Identifier: Apache-2.0
/// @file tests/experiments/test_repeatability.cc
/// @brief Runs repeat and survive interruption (issue 8): frames, CSVs and VDBs are identical
/// for 1 and 2 threads and across reruns with the same seed; a crease run killed (SIGKILL) or
/// interrupted (SIGINT) and continued with --resume ends exactly where an uninterrupted run
/// ends, without duplicated frames or rows.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include <openvdb/openvdb.h>

#include "experiments/common/sweep.h"
#include "render/image_io.h"
#include "tests/support/process.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;
using namespace curvflow;
using curvflow::test::curvflowBinary;
using curvflow::test::runCommand;
using curvflow::test::runCurvflow;

using curvflow::test::TempDir;

namespace {

std::string slurp(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
}

std::set<std::string> filesIn(const fs::path& dir) {
    std::set<std::string> names;
    if (!fs::is_directory(dir)) return names;
    for (const auto& e : fs::directory_iterator(dir)) names.insert(e.path().filename().string());
    return names;
}

/// stats.csv with the measured-time columns blanked: everything else must repeat exactly.
std::string statsWithoutTimings(const fs::path& csv) {
    experiments::CsvTable t = experiments::readCsv(csv);
    std::string s;
    for (auto& row : t.rows) {
        for (const char* c : {"evolve_seconds", "renorm_seconds", "render_seconds", "measure_seconds"})
            row[t.column(c)] = "-";
        for (const auto& cell : row) s += cell + ",";
        s += "\n";
    }
    return s;
}

openvdb::FloatGrid::Ptr readSurface(const fs::path& file) {
    openvdb::io::File f(file.string());
    f.open();
    auto g = openvdb::gridPtrCast<openvdb::FloatGrid>(f.readGrid("surface"));
    f.close();
    return g;
}

/// Same active topology and bit-identical values (VDB files differ in their UUIDs).
void expectSameGrid(const fs::path& a, const fs::path& b) {
    const auto ga = readSurface(a), gb = readSurface(b);
    ASSERT_TRUE(ga && gb);
    ASSERT_EQ(ga->activeVoxelCount(), gb->activeVoxelCount()) << a << " vs " << b;
    auto acc = gb->getConstAccessor();
    std::size_t differ = 0;
    for (auto it = ga->cbeginValueOn(); it; ++it) {
        if (!acc.isValueOn(it.getCoord()) || acc.getValue(it.getCoord()) != *it) ++differ;
    }
    EXPECT_EQ(differ, 0u) << a << " vs " << b;
}

/// Every frame (PNG bytes, EXR pixels of every channel) and the stats of two crease runs.
void expectSameCreaseRun(const fs::path& a, const fs::path& b) {
    EXPECT_EQ(statsWithoutTimings(a / "stats.csv"), statsWithoutTimings(b / "stats.csv"));
    const auto frames = filesIn(a / "frames");
    EXPECT_EQ(frames, filesIn(b / "frames"));
    for (const std::string& f : frames) {
        if (f.size() > 4 && f.substr(f.size() - 4) == ".png") {
            EXPECT_EQ(slurp(a / "frames" / f), slurp(b / "frames" / f)) << f;
        } else if (f.size() > 4 && f.substr(f.size() - 4) == ".exr") {
            const render::Image ia = render::readExr(a / "frames" / f);
            const render::Image ib = render::readExr(b / "frames" / f);
            ASSERT_EQ(ia.channelNames(), ib.channelNames()) << f;
            for (const auto& c : ia.channelNames()) {
                const auto &ca = ia.channel(c), &cb = ib.channel(c);  // bitwise: NaN marks misses
                ASSERT_EQ(ca.size(), cb.size());
                EXPECT_EQ(std::memcmp(ca.data(), cb.data(), ca.size() * sizeof(float)), 0)
                    << f << " channel " << c;
            }
        }
    }
}

const std::string kCreaseAnySize =
    "experiment crease --input scene:csg,voxels=20,noise=0.3,seed=3 --no-movie ";
const std::string kCrease = kCreaseAnySize + "--size 40x40 ";

}  // namespace

TEST(Repeatability, CreaseRunIsIdenticalForOneAndTwoThreadsAndAcrossReruns) {
    TempDir t("cf-repeat");
    const fs::path one = t.path / "one", two = t.path / "two", again = t.path / "again";
    ASSERT_EQ(runCurvflow("--quiet --threads 1 " + kCrease + "--iterations 4 --save-every 2 --out " +
                          one.string()).exitCode, 0);
    ASSERT_EQ(runCurvflow("--quiet --threads 2 " + kCrease + "--iterations 4 --save-every 2 --out " +
                          two.string()).exitCode, 0);
    ASSERT_EQ(runCurvflow("--quiet --threads 2 " + kCrease + "--iterations 4 --save-every 2 --out " +
                          again.string()).exitCode, 0);
    expectSameCreaseRun(one, two);
    expectSameCreaseRun(two, again);
    for (const char* snap : {"0002.vdb", "0004.vdb"}) {
        expectSameGrid(one / "snapshots" / snap, two / "snapshots" / snap);
        expectSameGrid(two / "snapshots" / snap, again / "snapshots" / snap);
    }
    EXPECT_EQ(slurp(one / "montage.png"), slurp(two / "montage.png"));
}

TEST(Repeatability, SmoothIsIdenticalForOneAndTwoThreadsAndTheSeedChangesTheNoise) {
    TempDir t("cf-repeat-smooth");
    const std::string args = "smooth --scene sphere,voxels=20,noise=0.4,seed=";
    const std::string tail = " --method aniso --iterations 3 --out ";
    ASSERT_EQ(runCurvflow("--quiet --threads 1 " + args + "5" + tail + (t.path / "a").string()).exitCode, 0);
    ASSERT_EQ(runCurvflow("--quiet --threads 2 " + args + "5" + tail + (t.path / "b").string()).exitCode, 0);
    ASSERT_EQ(runCurvflow("--quiet --threads 2 " + args + "6" + tail + (t.path / "c").string()).exitCode, 0);
    expectSameGrid(t.path / "a" / "final.vdb", t.path / "b" / "final.vdb");
    experiments::CsvTable a = experiments::readCsv(t.path / "a" / "stats.csv");
    experiments::CsvTable c = experiments::readCsv(t.path / "c" / "stats.csv");
    EXPECT_NE(a.text(0, "energy"), c.text(0, "energy")) << "another seed, other noise";
}

TEST(Resume, KilledCreaseRunResumesToTheUninterruptedResult) {
    TempDir t("cf-resume-kill");
    const fs::path full = t.path / "full", cut = t.path / "cut";
    const std::string args = kCrease + "--iterations 10 --save-every 3 --out ";
    ASSERT_EQ(runCurvflow("--quiet " + args + full.string()).exitCode, 0);
    // kill -9 once iteration 4 is on disk (header + 5 rows): snapshots 3 exist, 6 not yet
    const std::string cmd = "( " + curvflowBinary() + " --quiet " + args + cut.string() +
                            " & pid=$!; i=0; while [ \"$(cat " + (cut / "stats.csv").string() +
                            " 2>/dev/null | wc -l)\" -lt 6 ] && [ $i -lt 3000 ]; do sleep 0.01; "
                            "i=$((i+1)); done; kill -KILL $pid; wait $pid; echo exit=$? pid=$pid )";
    const auto killed = runCommand(cmd);
    ASSERT_NE(killed.out.find("exit=137"), std::string::npos) << killed.out << killed.err;
    // whether the kill caught a write half-way is luck; make sure one such temporary exists
    const std::string pid = killed.out.substr(killed.out.find("pid=") + 4);
    const std::string writer = pid.substr(0, pid.find_first_not_of("0123456789"));
    std::ofstream(cut / "frames" / (".0004.png.tmp." + writer + ".99")) << "half a frame";
    std::ofstream(cut / "snapshots" / (".0003.vdb.tmp." + writer + ".98")) << "half a grid";
    const nlohmann::json record = nlohmann::json::parse(slurp(cut / "manifest.json"));
    EXPECT_EQ(record["status"], "running") << "a killed run says it did not finish";

    const auto resumed = runCurvflow("--quiet " + args + cut.string() + " --resume");
    ASSERT_EQ(resumed.exitCode, 0) << resumed.err;
    expectSameCreaseRun(full, cut);
    EXPECT_EQ(experiments::readCsv(cut / "stats.csv").rows.size(), 11u) << "no duplicated rows";
    expectSameGrid(full / "snapshots" / "0010.vdb", cut / "snapshots" / "0010.vdb");
    EXPECT_EQ(filesIn(full / "snapshots"), filesIn(cut / "snapshots")) << "no stale temporaries";
    const nlohmann::json done = nlohmann::json::parse(slurp(cut / "manifest.json"));
    EXPECT_EQ(done["status"], "ok");
    EXPECT_GE(done["parameters"]["resumed_from_iteration"].get<int>(), 3);
}

TEST(Resume, InterruptedCreaseRunStopsCleanlyAndContinues) {
    TempDir t("cf-resume-int");
    const fs::path full = t.path / "full", cut = t.path / "cut";
    const std::string tail = "--iterations 12 --save-every 5 --out ";
    const std::string args = kCrease + tail;
    ASSERT_EQ(runCurvflow("--quiet " + args + full.string()).exitCode, 0);
    const std::string cmd = "( " + curvflowBinary() + " --quiet " + args + cut.string() +
                            " & pid=$!; i=0; while [ \"$(cat " + (cut / "stats.csv").string() +
                            " 2>/dev/null | wc -l)\" -lt 4 ] && [ $i -lt 3000 ]; do sleep 0.01; "
                            "i=$((i+1)); done; kill -INT $pid; wait $pid; echo exit=$? )";
    const auto stopped = runCommand(cmd);
    ASSERT_NE(stopped.out.find("exit=2"), std::string::npos) << stopped.out << stopped.err;
    EXPECT_EQ(std::count(stopped.err.begin(), stopped.err.end(), '\n'), 1) << stopped.err;
    EXPECT_NE(stopped.err.find("--resume"), std::string::npos) << stopped.err;
    const nlohmann::json record = nlohmann::json::parse(slurp(cut / "manifest.json"));
    EXPECT_EQ(record["status"], "interrupted");
    // a consistent folder: every row has its frames, the last row its snapshot
    const auto rows = experiments::readCsv(cut / "stats.csv").rows.size();
    EXPECT_EQ(filesIn(cut / "frames").size(), 2 * rows);
    EXPECT_TRUE(fs::exists(cut / "montage.png"));

    // a different option is refused
    const auto changed = runCurvflow("--quiet " + kCreaseAnySize + "--size 41x40 " + tail +
                                     cut.string() + " --resume");
    EXPECT_EQ(changed.exitCode, 1);
    EXPECT_NE(changed.err.find("--size \"41x40\" differs"), std::string::npos) << changed.err;

    const auto resumed = runCurvflow("--quiet " + args + cut.string() + " --resume");
    ASSERT_EQ(resumed.exitCode, 0) << resumed.err;
    expectSameCreaseRun(full, cut);
}

TEST(Resume, IsoContinuesFromASnapshotWhereItProcessedItsNormals) {
    // iso processes its normals every 4th iteration (its default normalEvery): the run of 6
    // iterations saved snapshots 0, 2, 4 and 6, and continuing it to 10 starts again from 4,
    // where the uninterrupted run had processed them, not from 6, where it had not.
    TempDir t("cf-resume-iso");
    const fs::path full = t.path / "full", cut = t.path / "cut";
    const std::string args = kCrease + "--method iso --save-every 2 --iterations ";
    ASSERT_EQ(runCurvflow("--quiet " + args + "10 --out " + full.string()).exitCode, 0);
    ASSERT_EQ(runCurvflow("--quiet " + args + "6 --out " + cut.string()).exitCode, 0);
    const auto resumed = runCurvflow("--quiet " + args + "10 --out " + cut.string() + " --resume");
    ASSERT_EQ(resumed.exitCode, 0) << resumed.err;
    const nlohmann::json done = nlohmann::json::parse(slurp(cut / "manifest.json"));
    EXPECT_EQ(done["parameters"]["resumed_from_iteration"].get<int>(), 4);
    expectSameCreaseRun(full, cut);
    expectSameGrid(full / "snapshots" / "0010.vdb", cut / "snapshots" / "0010.vdb");
}

TEST(Resume, NothingToResumeIsOneLine) {
    TempDir t("cf-resume-none");
    const auto r = runCurvflow("--quiet " + kCrease + "--iterations 2 --resume --out " +
                               (t.path / "nothing").string());
    EXPECT_NE(r.exitCode, 0);
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_NE(r.err.find("no earlier run to resume"), std::string::npos) << r.err;
}
