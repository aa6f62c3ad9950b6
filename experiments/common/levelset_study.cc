// SPDX-License-Identifier: Apache-2.0
// Placeholder so the convergence command links; the implementation follows.
#include "experiments/common/levelset_study.h"

#include "curvature/util/error.h"

namespace curvflow::experiments {

void LevelsetStudyOptions::addTo(CLI::App& app) {
    app.add_option("--ls-resolutions", resolutions, "level-set part: sphere voxels across the diameter (dx, dx/2, dx/4)")->capture_default_str();
}

std::vector<SweepTable> levelsetStudyTables() { return {}; }

std::vector<SweepTask> levelsetStudyTasks(const LevelsetStudyOptions&,
                                          const std::set<std::string>&) {
    return {};
}

bool isLevelsetStudyTask(const SweepTask& task) {
    const std::string kind = task.params.value("kind", std::string());
    return kind.rfind("levelset-", 0) == 0 || kind == "stability";
}

void runLevelsetStudyTask(TaskContext& t) {
    throw ConfigError("levelset study: task '" + t.task().label + "' not implemented yet");
}

void finishLevelsetStudy(const std::filesystem::path&, const nlohmann::json&, Manifest&) {}

}  // namespace curvflow::experiments
