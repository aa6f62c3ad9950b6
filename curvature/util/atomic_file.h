// SPDX-License-Identifier: Apache-2.0
/// @file curvature/util/atomic_file.h
/// @brief Write a file under a temporary name and rename it into place, so that a failed or
/// interrupted run never leaves a half-written output behind.
#pragma once

#include <filesystem>
#include <cstddef>
#include <functional>
#include <string>

namespace curvflow {

/// @brief Call `write(tmpPath)` to produce the file under a unique temporary name in the same
/// folder, then rename it to `path` atomically. On any exception the temporary is removed and
/// the exception propagates; `path` is then untouched (an older file there stays as it was).
/// @throw IoError when the folder is missing or unwritable, or the rename fails.
void writeAtomically(const std::filesystem::path& path,
                     const std::function<void(const std::filesystem::path& tmpPath)>& write);

/// @brief Remove the temporaries that writeAtomically left in `dir` for writers that no
/// longer run: a process killed mid-write (SIGKILL, power loss) cannot clean up after itself.
/// Only names of writeAtomically's own form (`.NAME.tmp.PID.N`) whose PID is not a live
/// process are removed; the temporaries of a live writer and every other file stay.
/// @return how many were removed (a missing `dir` removes none).
std::size_t removeStaleTemporaries(const std::filesystem::path& dir);

/// @brief Write `contents` (text or bytes) to `path` atomically. @throw IoError
void writeFileAtomically(const std::filesystem::path& path, const std::string& contents);

/// @brief Read a whole file. @throw IoError naming the file.
std::string readFile(const std::filesystem::path& path);

/// @brief SHA-256 of a file's bytes as 64 lowercase hex digits. @throw IoError
std::string sha256File(const std::filesystem::path& path);

/// @brief SHA-256 of a byte string as 64 lowercase hex digits.
std::string sha256(const std::string& bytes);

}  // namespace curvflow
