// SPDX-License-Identifier: Apache-2.0
/// @file experiments/common/sweep.h
/// @brief Sweeps: an experiment as a list of independent tasks whose rows go into CSV tables.
///
/// A study (`experiment filters`, `experiment convergence`, ...) describes itself as a
/// SweepDefinition: its tables (columns), its tasks (a label and plain-JSON parameters each,
/// numbered 0..n-1 in a fixed order) and the function that runs one task. runSweep() does the
/// rest the same way for every study:
///
/// - `--plan` prints the task list (index, label, parameters, task folder) and the sweep's size,
///   and writes nothing;
/// - `--task-index i --task-count n` runs the shard {t : t mod n == i} (round robin, so shards
///   get similar mixes of cheap and dear tasks); `--tasks 3,7,12` runs exactly those;
/// - a task that throws is recorded as failed with its reason, the others go on, and the run
///   exits 2;
/// - the output folder gets `<table>.csv` for every table (first column `task`, rows in task
///   order, then in the order the task added them), `tasks/NNNN/` for files a task writes
///   (images), `sweep.json` (experiment, parameters, task count, tasks done and failed) and
///   `manifest.json`;
/// - when this run covered every task without failure, the study's finisher makes the charts,
///   montage and report **from the CSV files and tasks/ alone**.
///
/// `curvflow experiment collect SHARD_DIR... --out DIR` merges shard folders of one sweep
/// (same experiment, same parameters, same task count) into DIR and runs the same finisher, so
/// a sharded run and a single run give the same CSVs, apart from the columns a table declares
/// as timings (measured seconds or ns, which differ between any two runs). A task done by
/// several shards (a rerun with `--tasks`) is taken from the last folder given that has it
/// done. Missing or failed tasks are listed and collect exits 2 without writing DIR.
#pragma once

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "experiments/common/run.h"

namespace curvflow::experiments {

/// @brief One CSV table of a sweep: `name` gives the file `name.csv`; the column `task` is
/// written first, before `columns`. `timingColumns` (a subset of `columns`) hold measured
/// times; they are the only cells allowed to differ between a sharded and a single run.
struct SweepTable {
    std::string name;
    std::vector<std::string> columns;
    std::vector<std::string> timingColumns;
};

/// @brief One independent task: a unique human-readable label ("sphere h=0.05 bspline3") and
/// everything it needs as plain data.
struct SweepTask {
    std::string label;
    nlohmann::json params;
};

/// @brief A CSV row, formatted the same way everywhere: doubles with 10 significant digits
/// ("nan", "inf", "-inf" for non-finite values), integers exactly, strings quoted when they
/// hold a comma, a quote or a line break (RFC 4180).
class CsvRow {
public:
    CsvRow& operator<<(double v);
    CsvRow& operator<<(float v) { return *this << static_cast<double>(v); }
    CsvRow& operator<<(int v) { return *this << static_cast<std::int64_t>(v); }
    CsvRow& operator<<(long long v) { return *this << static_cast<std::int64_t>(v); }
    CsvRow& operator<<(unsigned v) { return *this << static_cast<std::int64_t>(v); }
    CsvRow& operator<<(unsigned long v) { return *this << static_cast<std::int64_t>(v); }
    CsvRow& operator<<(std::int64_t v);
    CsvRow& operator<<(bool v) { return *this << static_cast<std::int64_t>(v ? 1 : 0); }
    CsvRow& operator<<(const std::string& s);
    CsvRow& operator<<(const char* s) { return *this << std::string(s); }
    const std::vector<std::string>& cells() const { return mCells; }

private:
    std::vector<std::string> mCells;  // already escaped
};

/// @brief What a running task sees: its index and definition, a folder for its files, and
/// the tables it adds rows to.
class TaskContext {
public:
    TaskContext(int index, const SweepTask& task, std::filesystem::path outDir,
                const std::vector<SweepTable>& tables, Progress& progress);
    int index() const { return mIndex; }
    const SweepTask& task() const { return mTask; }
    const nlohmann::json& params() const { return mTask.params; }
    /// @brief `OUT/tasks/NNNN/`, created on first call. Write files there atomically.
    const std::filesystem::path& dir();
    /// @brief The path `dir()/name` relative to the output folder ("tasks/0007/mean.png"),
    /// for a CSV cell that names a task file.
    std::string relative(const std::string& name) const;
    /// @brief Append a row to `table`. @throw ConfigError for an unknown table or a row whose
    /// cell count differs from the table's columns (a programming error, caught by tests)
    void addRow(const std::string& table, const CsvRow& row);
    Progress& progress() { return mProgress; }

    /// @brief The rows added so far, by table name (runSweep reads them).
    const std::map<std::string, std::vector<std::vector<std::string>>>& rows() const {
        return mRows;
    }

private:
    int mIndex;
    const SweepTask& mTask;
    std::filesystem::path mOut, mDir;
    const std::vector<SweepTable>& mTables;
    Progress& mProgress;
    std::map<std::string, std::vector<std::vector<std::string>>> mRows;
};

/// @brief A study as a sweep.
struct SweepDefinition {
    std::string experiment;          ///< "filters" (the subcommand of `curvflow experiment`)
    std::vector<SweepTable> tables;
    std::vector<SweepTask> tasks;    ///< in a fixed order: the index is the task's identity
    nlohmann::json parameters;       ///< the options that define the sweep (shards must agree)
    std::function<void(TaskContext&)> run;  ///< runs one task; may throw (the task fails)
};

/// @brief Charts, montage, report and manifest results of a complete sweep, made from the CSV
/// files and tasks/ folders in `dir` alone (so `experiment collect` can run it), given the
/// sweep's `parameters`. Output files are written atomically; paths are added to `manifest`.
using SweepFinish = std::function<void(const std::filesystem::path& dir,
                                       const nlohmann::json& parameters, Manifest& manifest)>;

/// @brief The shard options every sweep accepts (under the --help heading "Sweep").
struct ShardOptions {
    int taskIndex = 0;
    int taskCount = 1;
    std::string tasks;     ///< "3,7,12": run exactly these (overrides index/count)
    bool plan = false;     ///< print the task list and exit
    std::string failTask;  ///< "3,7": make these tasks throw (for testing collect and reruns)

    /// @brief Register --task-index, --task-count, --tasks, --plan, --fail-task on `app`.
    void addTo(CLI::App& app);
    /// @brief The task indices this run does, in increasing order. @throw ConfigError
    std::vector<int> select(int taskCount) const;
};

/// @brief The options of `app` that define the sweep: every option, given or default, except
/// --out, the shard options, and `exclude` (e.g. options that only change how a result is
/// presented... only when that is truly so). Keys are option names without dashes; values are
/// the option's text as given or its default ("41", "0.1,0.2"), so a finisher parses numbers.
nlohmann::json sweepParameters(const CLI::App& app, const std::vector<std::string>& exclude = {});

/// @brief Run the selected tasks of `def` into `out` (see the file comment). Returns the exit
/// code: 0 all selected tasks done, 2 some failed (the others' rows are still written).
/// @throw ConfigError for bad shard options, IoError when the output cannot be written
int runSweep(const SweepDefinition& def, const SweepFinish& finish, const ShardOptions& shard,
             const std::filesystem::path& out, Manifest& manifest, const GlobalOptions& global);

/// @brief Make `finish` the finisher `experiment collect` uses for `experiment` (call it
/// where the experiment's subcommand is registered).
void registerSweepFinish(const std::string& experiment, SweepFinish finish);

/// @brief `curvflow experiment collect` (experiment_collect.cc uses this).
/// @return exit code (2 with the missing/failed tasks listed on stderr)
int collectSweep(const std::vector<std::filesystem::path>& shardDirs,
                 const std::filesystem::path& out, const GlobalOptions& global);

/// @brief A CSV file read back (RFC 4180 quoting), for finishers and tests.
struct CsvTable {
    std::vector<std::string> columns;
    std::vector<std::vector<std::string>> rows;
    /// @brief Index of column `name`. @throw IoError naming the column
    int column(const std::string& name) const;
    /// @brief Cell (row, column) as a number ("nan"/"inf" accepted). @throw IoError
    double number(std::size_t row, const std::string& name) const;
    const std::string& text(std::size_t row, const std::string& name) const;
};
/// @throw IoError naming the file and line
CsvTable readCsv(const std::filesystem::path& path);

}  // namespace curvflow::experiments
