// SPDX-License-Identifier: Apache-2.0
#include "experiments/common/sweep.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <mutex>
#include <set>
#include <sstream>

#include "curvature/util/atomic_file.h"
#include "curvature/util/error.h"

namespace fs = std::filesystem;
using nlohmann::json;

namespace curvflow::experiments {

namespace {

constexpr const char* kSweepFile = "sweep.json";
constexpr int kSweepFormat = 1;

std::string escapeCell(const std::string& s) {
    if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
    std::string q = "\"";
    for (char c : s) {
        if (c == '"') q += '"';
        q += c;
    }
    return q + '"';
}

std::string taskFolderName(int index) {
    std::ostringstream o;
    o << std::setw(4) << std::setfill('0') << index;
    return o.str();
}

std::vector<int> parseIndexList(const std::string& s, const char* option) {
    std::vector<int> v;
    std::stringstream in(s);
    std::string item;
    while (std::getline(in, item, ',')) {
        char* end = nullptr;
        errno = 0;
        const long x = std::strtol(item.c_str(), &end, 10);
        CF_CHECK(ConfigError, !item.empty() && end && *end == '\0' && errno == 0 && x >= 0 &&
                                  x < (1L << 30),
                 option, " '", s, "': expected task indices separated by commas (e.g. 3,7)");
        v.push_back(static_cast<int>(x));
    }
    CF_CHECK(ConfigError, !v.empty(), option, ": no task index given");
    std::sort(v.begin(), v.end());
    v.erase(std::unique(v.begin(), v.end()), v.end());
    return v;
}

std::map<std::string, SweepFinish>& finishers() {
    static std::map<std::string, SweepFinish> m;
    return m;
}

/// The rows of every table by task index.
using TableRows = std::map<int, std::vector<std::vector<std::string>>>;

std::string csvLine(const std::vector<std::string>& cells) {
    std::string line;
    for (std::size_t i = 0; i < cells.size(); ++i) {
        if (i) line += ',';
        line += cells[i];
    }
    return line + '\n';
}

/// Write every table of a (partial or complete) result, rows in task order.
void writeTables(const fs::path& out, const std::vector<SweepTable>& tables,
                 const std::map<std::string, TableRows>& rows, Manifest& manifest) {
    for (const SweepTable& t : tables) {
        std::string text;
        std::vector<std::string> header{"task"};
        for (const auto& c : t.columns) header.push_back(escapeCell(c));
        text += csvLine(header);
        auto it = rows.find(t.name);
        if (it != rows.end()) {
            for (const auto& [task, taskRows] : it->second) {
                for (const auto& r : taskRows) {
                    std::vector<std::string> cells{std::to_string(task)};
                    cells.insert(cells.end(), r.begin(), r.end());
                    text += csvLine(cells);
                }
            }
        }
        const fs::path file = out / (t.name + ".csv");
        writeFileAtomically(file, text);
        manifest.addOutput(file);
    }
}

json tablesJson(const std::vector<SweepTable>& tables) {
    json a = json::array();
    for (const auto& t : tables)
        a.push_back({{"name", t.name}, {"columns", t.columns}, {"timing_columns", t.timingColumns}});
    return a;
}

std::vector<SweepTable> tablesFromJson(const json& a) {
    std::vector<SweepTable> v;
    for (const auto& t : a) {
        v.push_back({t.at("name").get<std::string>(),
                     t.at("columns").get<std::vector<std::string>>(),
                     t.at("timing_columns").get<std::vector<std::string>>()});
    }
    return v;
}

void writeSweepRecord(const fs::path& out, const std::string& experiment,
                      const json& parameters, const std::vector<SweepTable>& tables,
                      const std::vector<SweepTask>& tasks, const std::set<int>& done,
                      const std::map<int, std::string>& failed, Manifest& manifest) {
    json j;
    j["format"] = kSweepFormat;
    j["experiment"] = experiment;
    j["parameters"] = parameters;
    j["task_count"] = tasks.size();
    j["tables"] = tablesJson(tables);
    j["tasks_done"] = std::vector<int>(done.begin(), done.end());
    json f = json::array();
    for (const auto& [i, reason] : failed)
        f.push_back({{"task", i}, {"label", tasks.at(i).label}, {"reason", reason}});
    j["tasks_failed"] = f;
    json labels = json::array();
    for (const auto& t : tasks) labels.push_back(t.label);
    j["task_labels"] = labels;
    const fs::path file = out / kSweepFile;
    writeFileAtomically(file, j.dump(2) + "\n");
    manifest.addOutput(file);
}

void runFinish(const SweepFinish& finish, const fs::path& out, const json& parameters,
               Manifest& manifest) {
    if (!finish) return;
    manifest.phase("finish", [&] { finish(out, parameters, manifest); });
}

}  // namespace

// ---- CsvRow ----

CsvRow& CsvRow::operator<<(double v) {
    if (std::isnan(v)) {
        mCells.emplace_back("nan");
    } else if (std::isinf(v)) {
        mCells.emplace_back(v > 0 ? "inf" : "-inf");
    } else {
        char buf[32];
        std::snprintf(buf, sizeof buf, "%.10g", v);
        mCells.emplace_back(buf);
    }
    return *this;
}

CsvRow& CsvRow::operator<<(std::int64_t v) {
    mCells.push_back(std::to_string(v));
    return *this;
}

CsvRow& CsvRow::operator<<(const std::string& s) {
    mCells.push_back(escapeCell(s));
    return *this;
}

// ---- TaskContext ----

TaskContext::TaskContext(int index, const SweepTask& task, fs::path outDir,
                         const std::vector<SweepTable>& tables, Progress& progress)
    : mIndex(index), mTask(task), mOut(std::move(outDir)), mTables(tables), mProgress(progress) {}

const fs::path& TaskContext::dir() {
    if (mDir.empty()) {
        const fs::path d = mOut / "tasks" / taskFolderName(mIndex);
        makeOutputDir(d);
        mDir = d;
    }
    return mDir;
}

std::string TaskContext::relative(const std::string& name) const {
    return (fs::path("tasks") / taskFolderName(mIndex) / name).generic_string();
}

void TaskContext::addRow(const std::string& table, const CsvRow& row) {
    auto t = std::find_if(mTables.begin(), mTables.end(),
                          [&](const SweepTable& x) { return x.name == table; });
    CF_CHECK(ConfigError, t != mTables.end(), "sweep task ", mIndex, ": no table '", table, "'");
    CF_CHECK(ConfigError, row.cells().size() == t->columns.size(), "sweep task ", mIndex,
             ": table '", table, "' has ", t->columns.size(), " columns, row has ",
             row.cells().size());
    mRows[table].push_back(row.cells());
}

// ---- ShardOptions ----

void ShardOptions::addTo(CLI::App& app) {
    const char* group = "Sweep";
    app.add_option("--task-index", taskIndex, "run the shard of tasks t with t mod COUNT == INDEX")
        ->check(CLI::NonNegativeNumber)
        ->capture_default_str()
        ->group(group);
    app.add_option("--task-count", taskCount, "number of shards the sweep is split into")
        ->check(CLI::PositiveNumber)
        ->capture_default_str()
        ->group(group);
    app.add_option("--tasks", tasks, "run exactly these tasks (e.g. 3,7: a rerun of failed ones)")
        ->group(group);
    app.add_flag("--plan", plan, "print the task list (index, label, parameters, folder) and exit")
        ->group(group);
    app.add_option("--fail-task", failTask,
                   "make these tasks fail on purpose (testing collect and reruns)")
        ->group(group);
}

std::vector<int> ShardOptions::select(int n) const {
    std::vector<int> v;
    if (!tasks.empty()) {
        v = parseIndexList(tasks, "--tasks");
        CF_CHECK(ConfigError, v.back() < n, "--tasks ", tasks, ": the sweep has ", n,
                 " tasks (0..", n - 1, ")");
        return v;
    }
    CF_CHECK(ConfigError, taskCount >= 1 && taskIndex >= 0 && taskIndex < taskCount,
             "--task-index ", taskIndex, " must be in 0..--task-count-1 (", taskCount - 1, ")");
    for (int t = taskIndex; t < n; t += taskCount) v.push_back(t);
    return v;
}

json sweepParameters(const CLI::App& app, const std::vector<std::string>& exclude) {
    static const std::set<std::string> kNotParameters = {
        "out", "task-index", "task-count", "tasks", "plan", "fail-task", "help", "threads", "quiet"};
    json p = json::object();
    for (const CLI::Option* o : app.get_options()) {
        std::string name = o->get_name(false, true);
        const auto comma = name.find(',');
        if (comma != std::string::npos) name = name.substr(0, comma);
        while (!name.empty() && name[0] == '-') name.erase(0, 1);
        if (name.empty() || kNotParameters.count(name) ||
            std::find(exclude.begin(), exclude.end(), name) != exclude.end())
            continue;
        const auto& results = o->results();
        if (!results.empty()) {
            p[name] = results.size() == 1 ? json(results[0]) : json(results);
        } else {
            p[name] = o->get_default_str();
        }
    }
    return p;
}

// ---- runSweep ----

int runSweep(const SweepDefinition& def, const SweepFinish& finish, const ShardOptions& shard,
             const fs::path& out, Manifest& manifest, const GlobalOptions& global) {
    const int n = static_cast<int>(def.tasks.size());
    CF_CHECK(ConfigError, n > 0, "experiment ", def.experiment, ": the sweep has no tasks");
    {
        std::set<std::string> labels;
        for (const auto& t : def.tasks)
            CF_CHECK(ConfigError, labels.insert(t.label).second, "experiment ", def.experiment,
                     ": two tasks are labelled '", t.label, "'");
    }
    const std::vector<int> selected = shard.select(n);
    std::set<int> failOnPurpose;
    if (!shard.failTask.empty())
        for (int i : parseIndexList(shard.failTask, "--fail-task")) failOnPurpose.insert(i);

    if (shard.plan) {
        std::cout << "# experiment " << def.experiment << ": " << n << " tasks, this run "
                  << selected.size() << "\n# index\tlabel\tparameters\tfolder\n";
        for (int i : selected) {
            std::cout << i << '\t' << def.tasks[i].label << '\t' << def.tasks[i].params.dump()
                      << '\t' << (out / "tasks" / taskFolderName(i)).string() << '\n';
        }
        return kExitOk;
    }

    makeOutputDir(out);
    manifest.setParameter("sweep", {{"experiment", def.experiment},
                                    {"task_count", n},
                                    {"tasks_selected", selected}});
    TerminalProgress progress(global.quiet);
    std::map<std::string, TableRows> rows;
    std::set<int> done;
    std::map<int, std::string> failed;
    progress.begin("experiment " + def.experiment, static_cast<std::int64_t>(selected.size()));
    manifest.phase("tasks", [&] {
        for (int i : selected) {
            progress.status(def.tasks[i].label);
            TaskContext ctx(i, def.tasks[i], out, def.tables, progress);
            try {
                CF_CHECK(NumericalError, !failOnPurpose.count(i), "failed on purpose (--fail-task)");
                def.run(ctx);
                for (const auto& [table, r] : ctx.rows()) rows[table][i] = r;
                done.insert(i);
            } catch (const std::exception& e) {
                failed[i] = e.what();
                if (!global.quiet)
                    std::cerr << "curvflow: experiment " << def.experiment << ": task " << i
                              << " (" << def.tasks[i].label << ") failed: " << e.what() << "\n";
            }
            progress.advance();
        }
    });
    progress.end();

    writeTables(out, def.tables, rows, manifest);
    writeSweepRecord(out, def.experiment, def.parameters, def.tables, def.tasks, done, failed,
                     manifest);
    const bool complete = failed.empty() && static_cast<int>(done.size()) == n;
    manifest.results()["tasks_done"] = done.size();
    manifest.results()["tasks_failed"] = failed.size();
    manifest.results()["complete"] = complete;
    if (complete) runFinish(finish, out, def.parameters, manifest);
    manifest.setStatus(failed.empty() ? "ok" : "failed",
                       failed.empty() ? std::string()
                                      : detail::concat(failed.size(), " of ", selected.size(),
                                                       " tasks failed"));
    manifest.write(out);
    if (!failed.empty()) {
        std::string list;
        for (const auto& [i, r] : failed) list += (list.empty() ? "" : ",") + std::to_string(i);
        std::cerr << "curvflow: experiment " << def.experiment << ": " << failed.size() << " of "
                  << selected.size() << " tasks failed (rerun them with --tasks " << list
                  << ")\n";
        return kExitFailed;
    }
    return kExitOk;
}

void registerSweepFinish(const std::string& experiment, SweepFinish finish) {
    finishers()[experiment] = std::move(finish);
}

// ---- collect ----

namespace {

/// One shard folder and its sweep record.
struct Shard {
    fs::path dir;
    json record;
};

/// The sweep records of the shard folders, checked to be shards of one sweep.
std::vector<Shard> readShards(const std::vector<fs::path>& shardDirs) {
    std::vector<Shard> shards;
    for (const fs::path& d : shardDirs) {
        const fs::path f = d / kSweepFile;
        std::ifstream in(f);
        CF_CHECK(IoError, in, f.string(), ": not a sweep folder (no readable ", kSweepFile, ")");
        json j;
        try {
            in >> j;
        } catch (const std::exception& e) {
            throw IoError(detail::concat(f.string(), ": not valid JSON (", e.what(), ")"));
        }
        CF_CHECK(IoError, j.is_object() && j.value("format", 0) == kSweepFormat &&
                              j.contains("experiment") && j.contains("parameters") &&
                              j.contains("task_count") && j.contains("tables"),
                 f.string(), ": not a curvflow sweep record");
        shards.push_back({d, std::move(j)});
    }
    const json& first = shards.front().record;
    const std::string experiment = first["experiment"].get<std::string>();
    for (const Shard& s : shards) {
        CF_CHECK(ConfigError, s.record["experiment"] == first["experiment"],
                 s.dir.string(), ": a shard of experiment ", s.record["experiment"].dump(),
                 ", not ", experiment);
        CF_CHECK(ConfigError, s.record["task_count"] == first["task_count"] &&
                                  s.record["parameters"] == first["parameters"] &&
                                  s.record["tables"] == first["tables"],
                 s.dir.string(), ": a shard of a different sweep (its parameters or task count "
                                 "differ from ", shards.front().dir.string(), ")");
    }
    return shards;
}

/// Which shard supplies each task: the last one given that has it done. @throw Error (exit
/// 2: the run is incomplete, not misconfigured) listing the tasks no shard has done
std::map<int, std::size_t> taskSources(const std::vector<Shard>& shards) {
    const json& first = shards.front().record;
    const std::string experiment = first["experiment"].get<std::string>();
    const int n = first["task_count"].get<int>();
    std::map<int, std::size_t> source;
    std::map<int, std::string> failedReason;
    for (std::size_t s = 0; s < shards.size(); ++s) {
        for (const auto& f : shards[s].record["tasks_failed"])
            failedReason[f.at("task").get<int>()] = f.at("reason").get<std::string>();
    }
    for (std::size_t s = 0; s < shards.size(); ++s)
        for (int t : shards[s].record["tasks_done"].get<std::vector<int>>()) source[t] = s;

    std::vector<int> missing;
    for (int t = 0; t < n; ++t)
        if (!source.count(t)) missing.push_back(t);
    if (!missing.empty()) {
        std::ostringstream msg;
        msg << "experiment collect: " << missing.size() << " of " << n << " tasks of "
            << experiment << " are missing or failed:";
        for (int t : missing) {
            msg << ' ' << t;
            if (failedReason.count(t)) msg << " (failed: " << failedReason[t] << ")";
        }
        std::string list;
        for (int t : missing) list += (list.empty() ? "" : ",") + std::to_string(t);
        msg << "; rerun them with --tasks " << list << " into a new folder and collect again";
        throw Error(msg.str());
    }
    return source;
}

/// The rows of every table, each task's from its source shard.
std::map<std::string, TableRows> mergeRows(const std::vector<Shard>& shards,
                                           const std::vector<SweepTable>& tables,
                                           std::map<int, std::size_t>& source) {
    std::map<std::string, TableRows> rows;
    for (const SweepTable& t : tables) {
        std::vector<CsvTable> read(shards.size());
        std::vector<bool> loaded(shards.size(), false);
        for (const auto& [task, s] : source) {
            if (!loaded[s]) {
                read[s] = readCsv(shards[s].dir / (t.name + ".csv"));
                loaded[s] = true;
                CF_CHECK(IoError, read[s].columns.size() == t.columns.size() + 1,
                         (shards[s].dir / (t.name + ".csv")).string(),
                         ": columns differ from the sweep record");
            }
        }
        for (std::size_t s = 0; s < shards.size(); ++s) {
            if (!loaded[s]) continue;
            for (const auto& r : read[s].rows) {
                char* end = nullptr;
                const long task = std::strtol(r.at(0).c_str(), &end, 10);
                if (!source.count(static_cast<int>(task)) || source[task] != s) continue;
                std::vector<std::string> cells;
                for (std::size_t c = 1; c < r.size(); ++c) cells.push_back(escapeCell(r[c]));
                rows[t.name][static_cast<int>(task)].push_back(std::move(cells));
            }
        }
    }
    return rows;
}

/// Each task's folder, copied from its source shard into `out`.
void copyTaskFolders(const std::vector<Shard>& shards, const std::map<int, std::size_t>& source,
                     const fs::path& out) {
    for (const auto& [task, s] : source) {
        const fs::path from = shards[s].dir / "tasks" / taskFolderName(task);
        if (!fs::is_directory(from)) continue;
        const fs::path to = out / "tasks" / taskFolderName(task);
        std::error_code ec;
        if (fs::equivalent(from, to, ec)) continue;
        fs::remove_all(to, ec);
        fs::create_directories(to.parent_path(), ec);
        fs::copy(from, to, fs::copy_options::recursive | fs::copy_options::overwrite_existing,
                 ec);
        CF_CHECK(IoError, !ec, to.string(), ": cannot copy task files from ", from.string(), " (",
                 ec.message(), ")");
    }
}

}  // namespace

int collectSweep(const std::vector<fs::path>& shardDirs, const fs::path& out,
                 const GlobalOptions& global) {
    CF_CHECK(ConfigError, !shardDirs.empty(), "experiment collect: no shard folders given");
    const std::vector<Shard> shards = readShards(shardDirs);
    const json& first = shards.front().record;
    const std::string experiment = first["experiment"].get<std::string>();
    const int n = first["task_count"].get<int>();
    const std::vector<SweepTable> tables = tablesFromJson(first["tables"]);
    const std::vector<std::string> labels = first["task_labels"].get<std::vector<std::string>>();
    std::map<int, std::size_t> source = taskSources(shards);
    const std::map<std::string, TableRows> rows = mergeRows(shards, tables, source);

    Manifest manifest("experiment collect", global);
    manifest.setParameter("experiment", experiment);
    json dirs = json::array();
    for (const auto& s : shards) dirs.push_back(s.dir.string());
    manifest.setParameter("shards", dirs);
    makeOutputDir(out);
    copyTaskFolders(shards, source, out);
    std::vector<SweepTask> tasks;
    for (const auto& l : labels) tasks.push_back({l, json::object()});
    writeTables(out, tables, rows, manifest);
    std::set<int> done;
    for (int t = 0; t < n; ++t) done.insert(t);
    writeSweepRecord(out, experiment, first["parameters"], tables, tasks, done, {}, manifest);
    auto f = finishers().find(experiment);
    CF_CHECK(ConfigError, f != finishers().end(), "experiment collect: no experiment named '",
             experiment, "' in this build");
    runFinish(f->second, out, first["parameters"], manifest);
    manifest.results()["tasks_done"] = n;
    manifest.setStatus("ok");
    manifest.write(out);
    return kExitOk;
}

// ---- CSV reading ----

int CsvTable::column(const std::string& name) const {
    auto it = std::find(columns.begin(), columns.end(), name);
    CF_CHECK(IoError, it != columns.end(), "CSV has no column '", name, "'");
    return static_cast<int>(it - columns.begin());
}

const std::string& CsvTable::text(std::size_t row, const std::string& name) const {
    CF_CHECK(IoError, row < rows.size(), "CSV row ", row, " out of range");
    return rows[row].at(column(name));
}

double CsvTable::number(std::size_t row, const std::string& name) const {
    const std::string& s = text(row, name);
    if (s == "nan") return std::nan("");
    if (s == "inf") return HUGE_VAL;
    if (s == "-inf") return -HUGE_VAL;
    char* end = nullptr;
    const double v = std::strtod(s.c_str(), &end);
    CF_CHECK(IoError, !s.empty() && end && *end == '\0', "CSV column '", name, "' row ", row,
             ": '", s, "' is not a number");
    return v;
}

CsvTable readCsv(const fs::path& path) {
    std::ifstream in(path, std::ios::binary);
    CF_CHECK(IoError, in, path.string(), ": cannot read");
    std::stringstream ss;
    ss << in.rdbuf();
    const std::string text = ss.str();
    std::vector<std::vector<std::string>> records;
    std::vector<std::string> record;
    std::string cell;
    bool quoted = false, cellStarted = false;
    int line = 1;
    for (std::size_t i = 0; i < text.size(); ++i) {
        const char c = text[i];
        if (quoted) {
            if (c == '"') {
                if (i + 1 < text.size() && text[i + 1] == '"') {
                    cell += '"';
                    ++i;
                } else {
                    quoted = false;
                }
            } else {
                if (c == '\n') ++line;
                cell += c;
            }
        } else if (c == '"' && !cellStarted) {
            quoted = cellStarted = true;
        } else if (c == ',') {
            record.push_back(std::move(cell));
            cell.clear();
            cellStarted = false;
        } else if (c == '\n' || c == '\r') {
            if (c == '\r' && i + 1 < text.size() && text[i + 1] == '\n') ++i;
            record.push_back(std::move(cell));
            cell.clear();
            cellStarted = false;
            records.push_back(std::move(record));
            record.clear();
            ++line;
        } else {
            cell += c;
            cellStarted = true;
        }
    }
    CF_CHECK(IoError, !quoted, path.string(), ":", line, ": unterminated quoted cell");
    if (cellStarted || !record.empty()) {
        record.push_back(std::move(cell));
        records.push_back(std::move(record));
    }
    CF_CHECK(IoError, !records.empty(), path.string(), ": empty CSV (no header)");
    CsvTable t;
    t.columns = std::move(records.front());
    for (std::size_t r = 1; r < records.size(); ++r) {
        CF_CHECK(IoError, records[r].size() == t.columns.size(), path.string(), ": row ", r,
                 " has ", records[r].size(), " cells, the header ", t.columns.size());
        t.rows.push_back(std::move(records[r]));
    }
    return t;
}

}  // namespace curvflow::experiments
