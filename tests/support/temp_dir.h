// SPDX-License-Identifier: Apache-2.0
/// @file tests/support/temp_dir.h
/// @brief A fresh folder under the system's temporary directory for one test (named after the
/// test and the process, so parallel CTest runs never share one), removed afterwards.
#pragma once

#include <unistd.h>

#include <filesystem>
#include <string>

namespace curvflow::test {

struct TempDir {
    std::filesystem::path path;
    explicit TempDir(const std::string& name)
        : path(std::filesystem::temp_directory_path() /
               (name + "-" + std::to_string(::getpid()))) {
        std::filesystem::remove_all(path);
        std::filesystem::create_directories(path);
    }
    ~TempDir() {
        std::error_code ec;
        std::filesystem::remove_all(path, ec);
    }
    TempDir(const TempDir&) = delete;
    TempDir& operator=(const TempDir&) = delete;
};

}  // namespace curvflow::test
