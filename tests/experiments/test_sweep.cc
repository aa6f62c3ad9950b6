// SPDX-License-Identifier: Apache-2.0
// Sweeps (experiments/common/sweep.h): CSV round trip, shard selection, and the contract that
// sharded runs + collect give the single run's tables, with failures visible and rerunnable.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

#include "curvature/util/atomic_file.h"
#include "curvature/util/error.h"
#include "experiments/common/sweep.h"

namespace fs = std::filesystem;
using namespace curvflow;
using namespace curvflow::experiments;

namespace {

fs::path freshDir(const std::string& name) {
    const fs::path d = fs::temp_directory_path() / ("curvflow_sweep_" + name);
    fs::remove_all(d);
    return d;
}

std::string slurp(const fs::path& p) {
    std::ifstream in(p);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
}

/// A toy study: task i integrates x^i over [0, 1] with n midpoints; its rows are known exactly
/// up to the midpoint rule's error, and it writes a file into its task folder.
SweepDefinition toySweep(int tasks) {
    SweepDefinition def;
    def.experiment = "toy-sweep-test";
    def.tables = {{"integrals", {"label", "power", "n", "estimate", "exact", "seconds"}, {"seconds"}},
                  {"notes", {"text"}, {}}};
    for (int i = 0; i < tasks; ++i)
        def.tasks.push_back({"x^" + std::to_string(i) + ", a \"label\"", {{"power", i}}});
    def.parameters = {{"n", 64}};
    def.run = [](TaskContext& t) {
        const int p = t.params().at("power").get<int>();
        for (int n : {16, 64}) {
            double s = 0;
            for (int k = 0; k < n; ++k) s += std::pow((k + 0.5) / n, p);
            t.addRow("integrals", CsvRow() << t.task().label << p << n << s / n << 1.0 / (p + 1)
                                           << 1e-3 * (t.index() + 1));
        }
        if (p % 2 == 0) t.addRow("notes", CsvRow() << "even, with a comma");
        writeFileAtomically(t.dir() / "value.txt", std::to_string(p));
    };
    return def;
}

int gFinishCalls = 0;
void toyFinish(const fs::path& dir, const nlohmann::json& params, Manifest& manifest) {
    ++gFinishCalls;
    const CsvTable t = readCsv(dir / "integrals.csv");
    double worst = 0;
    for (std::size_t r = 0; r < t.rows.size(); ++r)
        worst = std::max(worst, std::abs(t.number(r, "estimate") - t.number(r, "exact")));
    writeFileAtomically(dir / "report.md",
                        "worst " + std::to_string(worst) + " n " + params.at("n").dump() + "\n");
    manifest.results()["worst"] = worst;
}

/// The table with its timing columns blanked (they are measured, so they may differ).
std::string withoutTimings(const fs::path& csv, const std::string& timingColumn) {
    CsvTable t = readCsv(csv);
    const int c = timingColumn.empty() ? -1 : t.column(timingColumn);
    std::string s;
    for (auto& r : t.rows) {
        if (c >= 0) r[c] = "-";
        for (const auto& cell : r) s += cell + "|";
        s += "\n";
    }
    return s;
}

}  // namespace

TEST(Sweep, CsvCellsRoundTripWithQuotesAndNonFiniteNumbers) {
    const fs::path d = freshDir("csv");
    fs::create_directories(d);
    CsvRow row;
    row << "a,b" << "say \"hi\"" << 1.0 / 3.0 << std::nan("") << -HUGE_VAL << 42 << true;
    std::string line;
    for (std::size_t i = 0; i < row.cells().size(); ++i) line += (i ? "," : "") + row.cells()[i];
    writeFileAtomically(d / "t.csv", "s,q,x,n,m,i,b\n" + line + "\n");
    const CsvTable t = readCsv(d / "t.csv");
    ASSERT_EQ(t.rows.size(), 1u);
    EXPECT_EQ(t.text(0, "s"), "a,b");
    EXPECT_EQ(t.text(0, "q"), "say \"hi\"");
    EXPECT_DOUBLE_EQ(t.number(0, "x"), 0.3333333333);  // 10 significant digits
    EXPECT_TRUE(std::isnan(t.number(0, "n")));
    EXPECT_EQ(t.number(0, "m"), -HUGE_VAL);
    EXPECT_EQ(t.number(0, "i"), 42);
    EXPECT_EQ(t.number(0, "b"), 1);
    EXPECT_THROW(t.column("nope"), IoError);
    writeFileAtomically(d / "bad.csv", "a,b\n1\n");
    EXPECT_THROW(readCsv(d / "bad.csv"), IoError);
}

TEST(Sweep, ShardsPartitionTheTasksRoundRobin) {
    std::set<int> all;
    for (int i = 0; i < 3; ++i) {
        ShardOptions s;
        s.taskIndex = i;
        s.taskCount = 3;
        for (int t : s.select(10)) {
            EXPECT_EQ(t % 3, i);
            EXPECT_TRUE(all.insert(t).second) << "task " << t << " in two shards";
        }
    }
    EXPECT_EQ(all.size(), 10u);
    ShardOptions explicitTasks;
    explicitTasks.tasks = "7,3,3";
    EXPECT_EQ(explicitTasks.select(10), (std::vector<int>{3, 7}));
    explicitTasks.tasks = "10";
    EXPECT_THROW(explicitTasks.select(10), ConfigError);
    explicitTasks.tasks = "x";
    EXPECT_THROW(explicitTasks.select(10), ConfigError);
    ShardOptions bad;
    bad.taskIndex = 2;
    bad.taskCount = 2;
    EXPECT_THROW(bad.select(10), ConfigError);
}

TEST(Sweep, RowsOfTheWrongWidthOrTableAreRefused) {
    SweepDefinition def = toySweep(1);
    SweepTask task{"t", {}};
    curvflow::Progress silent;
    TaskContext t(0, task, freshDir("width"), def.tables, silent);
    EXPECT_THROW(t.addRow("integrals", CsvRow() << 1), ConfigError);
    EXPECT_THROW(t.addRow("nope", CsvRow() << 1), ConfigError);
}

TEST(Sweep, ShardedRunsCollectToTheSingleRun) {
    GlobalOptions quiet;
    quiet.quiet = true;
    registerSweepFinish("toy-sweep-test", toyFinish);
    const SweepDefinition def = toySweep(5);

    const fs::path single = freshDir("single");
    {
        Manifest m("experiment toy", quiet);
        gFinishCalls = 0;
        EXPECT_EQ(runSweep(def, toyFinish, ShardOptions{}, single, m, quiet), kExitOk);
        EXPECT_EQ(gFinishCalls, 1);
    }
    std::vector<fs::path> shards;
    for (int i = 0; i < 2; ++i) {
        shards.push_back(freshDir("shard" + std::to_string(i)));
        ShardOptions s;
        s.taskIndex = i;
        s.taskCount = 2;
        Manifest m("experiment toy", quiet);
        gFinishCalls = 0;
        EXPECT_EQ(runSweep(def, toyFinish, s, shards.back(), m, quiet), kExitOk);
        EXPECT_EQ(gFinishCalls, 0) << "a shard is not a complete result";
        EXPECT_FALSE(fs::exists(shards.back() / "report.md"));
    }
    const fs::path merged = freshDir("merged");
    EXPECT_EQ(collectSweep(shards, merged, quiet), kExitOk);
    EXPECT_EQ(withoutTimings(merged / "integrals.csv", "seconds"),
              withoutTimings(single / "integrals.csv", "seconds"));
    EXPECT_EQ(slurp(merged / "notes.csv"), slurp(single / "notes.csv"));
    EXPECT_EQ(slurp(merged / "report.md"), slurp(single / "report.md"));
    for (int t = 0; t < 5; ++t) {
        const std::string f = "tasks/000" + std::to_string(t) + "/value.txt";
        EXPECT_EQ(slurp(merged / f), std::to_string(t)) << f;
    }
    // the midpoint rule: x^0 and x^1 exactly, x^4 with 64 midpoints to within 1e-3
    const CsvTable t = readCsv(merged / "integrals.csv");
    ASSERT_EQ(t.rows.size(), 10u);
    for (std::size_t r = 0; r < t.rows.size(); ++r) {
        EXPECT_EQ(t.number(r, "task"), static_cast<double>(r / 2)) << "rows in task order";
        EXPECT_NEAR(t.number(r, "estimate"), t.number(r, "exact"), 2e-3);
    }
}

TEST(Sweep, FailedTasksAreListedByCollectAndARerunCompletesTheResult) {
    GlobalOptions quiet;
    quiet.quiet = true;
    registerSweepFinish("toy-sweep-test", toyFinish);
    const SweepDefinition def = toySweep(4);
    const fs::path a = freshDir("fail_a");
    {
        ShardOptions s;
        s.failTask = "2";
        Manifest m("experiment toy", quiet);
        EXPECT_EQ(runSweep(def, toyFinish, s, a, m, quiet), kExitFailed);
    }
    const nlohmann::json record = nlohmann::json::parse(slurp(a / "sweep.json"));
    EXPECT_EQ(record["tasks_done"], nlohmann::json({0, 1, 3}));
    ASSERT_EQ(record["tasks_failed"].size(), 1u);
    EXPECT_EQ(record["tasks_failed"][0]["task"], 2);
    EXPECT_FALSE(fs::exists(a / "report.md"));
    EXPECT_EQ(readCsv(a / "integrals.csv").rows.size(), 6u) << "the others' rows are kept";

    const fs::path out = freshDir("fail_out");
    try {
        collectSweep({a}, out, quiet);
        ADD_FAILURE() << "collect of an incomplete sweep must fail";
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("2 (failed: failed on purpose"), std::string::npos)
            << e.what();
        EXPECT_NE(std::string(e.what()).find("--tasks 2"), std::string::npos) << e.what();
    }
    EXPECT_FALSE(fs::exists(out)) << "nothing written for an incomplete sweep";

    const fs::path rerun = freshDir("fail_rerun");
    {
        ShardOptions s;
        s.tasks = "2";
        Manifest m("experiment toy", quiet);
        EXPECT_EQ(runSweep(def, toyFinish, s, rerun, m, quiet), kExitOk);
    }
    EXPECT_EQ(collectSweep({a, rerun}, out, quiet), kExitOk);
    EXPECT_EQ(readCsv(out / "integrals.csv").rows.size(), 8u);
    EXPECT_TRUE(fs::exists(out / "report.md"));

    // shards of different sweeps do not mix
    SweepDefinition other = toySweep(4);
    other.parameters["n"] = 65;
    const fs::path b = freshDir("fail_other");
    Manifest m("experiment toy", quiet);
    runSweep(other, toyFinish, ShardOptions{}, b, m, quiet);
    EXPECT_THROW(collectSweep({a, b}, freshDir("fail_mixed"), quiet), ConfigError);
}
