// SPDX-License-Identifier: Apache-2.0
/// @file curvature/util/error.h
/// @brief Typed exceptions for configuration and I/O failures, thrown at setup time only.
///
/// Library code never prints and never exits: it throws one of these with a message that
/// says what was wrong, the value seen, what was expected and a hint. Only `experiments/`
/// turns them into one line on stderr and a non-zero exit code. Hot paths (one probe, one
/// sample, one voxel update) never throw: they return flags instead.
#pragma once

#include <sstream>
#include <stdexcept>
#include <string>

namespace curvflow {

/// @brief Base of every curvflow error.
class Error : public std::runtime_error {
public:
    explicit Error(const std::string& what) : std::runtime_error(what) {}
};

/// @brief A parameter, spec or option has a value that cannot work.
class ConfigError : public Error {
public:
    explicit ConfigError(const std::string& what) : Error(what) {}
};

/// @brief A file could not be read or written, or its contents are not what they claim.
class IoError : public Error {
public:
    explicit IoError(const std::string& what) : Error(what) {}
};

/// @brief A numerical procedure failed in a way the caller asked to be told of.
class NumericalError : public Error {
public:
    explicit NumericalError(const std::string& what) : Error(what) {}
};

namespace detail {
template <class... Args>
std::string concat(const Args&... args) {
    std::ostringstream os;
    (os << ... << args);
    return os.str();
}
}  // namespace detail

}  // namespace curvflow

/// Throw `ErrorType` with the streamed message when `cond` is false (setup code only).
/// Example: `CF_CHECK(ConfigError, support % 2 == 0, "support must be even, got ", support);`
#define CF_CHECK(ErrorType, cond, ...)                                     \
    do {                                                                   \
        if (!(cond)) throw ::curvflow::ErrorType(::curvflow::detail::concat(__VA_ARGS__)); \
    } while (0)
