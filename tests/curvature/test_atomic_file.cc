// SPDX-License-Identifier: Apache-2.0
/// @file tests/curvature/test_atomic_file.cc
/// @brief Output files appear whole or not at all; checksums match FIPS 180-4 test vectors.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "curvature/util/atomic_file.h"
#include "curvature/util/error.h"

namespace fs = std::filesystem;
using namespace curvflow;

namespace {

fs::path freshDir(const std::string& name) {
    const fs::path dir = fs::temp_directory_path() / ("curvflow-test-" + name + "-" +
                                                      std::to_string(::getpid()));
    fs::remove_all(dir);
    fs::create_directories(dir);
    return dir;
}

std::size_t entries(const fs::path& dir) {
    return static_cast<std::size_t>(std::distance(fs::directory_iterator(dir), {}));
}

}  // namespace

TEST(Sha256, MatchesFipsTestVectors) {
    EXPECT_EQ(sha256(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
    EXPECT_EQ(sha256("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
    EXPECT_EQ(sha256("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
              "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
    EXPECT_EQ(sha256(std::string(1000000, 'a')),
              "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
}

TEST(Sha256, FileEqualsBytes) {
    const fs::path dir = freshDir("sha");
    const std::string bytes(70000, '\x5a');
    writeFileAtomically(dir / "f.bin", bytes);
    EXPECT_EQ(sha256File(dir / "f.bin"), sha256(bytes));
    EXPECT_THROW(sha256File(dir / "missing"), IoError);
    fs::remove_all(dir);
}

TEST(AtomicFile, WritesWholeFileAndNoTemporary) {
    const fs::path dir = freshDir("atomic");
    writeFileAtomically(dir / "out.txt", "hello\n");
    EXPECT_EQ(readFile(dir / "out.txt"), "hello\n");
    EXPECT_EQ(entries(dir), 1u);
    fs::remove_all(dir);
}

TEST(AtomicFile, FailingWriterLeavesNothingBehind) {
    const fs::path dir = freshDir("fail");
    EXPECT_THROW(writeAtomically(dir / "out.bin",
                                 [](const fs::path& tmp) {
                                     std::ofstream(tmp) << "half of it";
                                     throw IoError("simulated failure half-way");
                                 }),
                 IoError);
    EXPECT_FALSE(fs::exists(dir / "out.bin"));
    EXPECT_EQ(entries(dir), 0u) << "the temporary file must be removed";
    fs::remove_all(dir);
}

TEST(AtomicFile, FailingWriterKeepsTheOlderFile) {
    const fs::path dir = freshDir("keep");
    writeFileAtomically(dir / "out.txt", "old");
    EXPECT_THROW(writeAtomically(dir / "out.txt",
                                 [](const fs::path& tmp) {
                                     std::ofstream(tmp) << "new but broken";
                                     throw IoError("simulated");
                                 }),
                 IoError);
    EXPECT_EQ(readFile(dir / "out.txt"), "old");
    EXPECT_EQ(entries(dir), 1u);
    fs::remove_all(dir);
}

TEST(AtomicFile, MissingFolderIsAnIoError) {
    const fs::path dir = freshDir("missing");
    try {
        writeFileAtomically(dir / "no" / "such" / "out.txt", "x");
        FAIL() << "expected IoError";
    } catch (const IoError& e) {
        EXPECT_NE(std::string(e.what()).find("does not exist"), std::string::npos) << e.what();
    }
    fs::remove_all(dir);
}

TEST(AtomicFile, UnwritableFolderIsAnIoError) {
    if (::geteuid() == 0) {
        // root ignores permission bits; a read-only bind is not available here, so use /proc,
        // which refuses file creation for everyone.
        EXPECT_THROW(writeFileAtomically("/proc/curvflow-test.txt", "x"), IoError);
        return;
    }
    const fs::path dir = freshDir("readonly");
    ::chmod(dir.c_str(), 0555);
    EXPECT_THROW(writeFileAtomically(dir / "out.txt", "x"), IoError);
    EXPECT_FALSE(fs::exists(dir / "out.txt"));
    ::chmod(dir.c_str(), 0755);
    fs::remove_all(dir);
}

TEST(AtomicFile, StaleTemporariesOfDeadWritersAreRemovedAndNothingElse) {
    const fs::path dir = freshDir("stale");
    // a writer that has exited: its pid is free (reaped), as after a SIGKILL mid-write
    const pid_t child = ::fork();
    ASSERT_GE(child, 0);
    if (child == 0) ::_exit(0);
    int status = 0;
    ASSERT_EQ(::waitpid(child, &status, 0), child);
    const std::string dead = std::to_string(child), alive = std::to_string(::getpid());
    const std::vector<std::string> stale = {".0005.png.tmp." + dead + ".18",
                                            ".stats.csv.tmp." + dead + ".0"};
    const std::vector<std::string> kept = {
        ".0006.png.tmp." + alive + ".2",  // this process is writing it
        ".0007.png.tmp.1.0",              // pid 1 is alive
        "0005.png", ".hidden", ".x.tmp.12ab.3", ".y.tmp..3", "z.tmp." + dead + ".1"};
    for (const auto& n : stale) std::ofstream(dir / n) << "half";
    for (const auto& n : kept) std::ofstream(dir / n) << "keep";
    EXPECT_EQ(removeStaleTemporaries(dir), stale.size());
    for (const auto& n : stale) EXPECT_FALSE(fs::exists(dir / n)) << n;
    for (const auto& n : kept) EXPECT_TRUE(fs::exists(dir / n)) << n;
    EXPECT_EQ(removeStaleTemporaries(dir / "missing"), 0u);
    fs::remove_all(dir);
}
