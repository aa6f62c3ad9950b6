// SPDX-License-Identifier: Apache-2.0
#include "tests/support/process.h"

#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace curvflow::test {

namespace {
std::string slurp(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::ostringstream ss;
    ss << in.rdbuf();
    return ss.str();
}
}  // namespace

ProcessResult runCommand(const std::string& command) {
    static std::atomic<int> counter{0};
    const std::string base = (std::filesystem::temp_directory_path() /
                              ("curvflow-proc-" + std::to_string(::getpid()) + "-" +
                               std::to_string(counter++)))
                                 .string();
    const std::string full = command + " >" + base + ".out 2>" + base + ".err </dev/null";
    const int status = std::system(full.c_str());
    ProcessResult r;
    r.exitCode = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    r.out = slurp(base + ".out");
    r.err = slurp(base + ".err");
    std::remove((base + ".out").c_str());
    std::remove((base + ".err").c_str());
    return r;
}

std::string curvflowBinary() {
#ifdef CURVFLOW_BIN_DIR
    return std::string(CURVFLOW_BIN_DIR) + "/curvflow";
#else
    return "curvflow";
#endif
}

ProcessResult runCurvflow(const std::string& args) {
    return runCommand(curvflowBinary() + " " + args);
}

}  // namespace curvflow::test
