// SPDX-License-Identifier: Apache-2.0
/// @file tests/main.cc
/// @brief Test entry point: initialise OpenVDB once, then run gtest.
#include <gtest/gtest.h>
#include <openvdb/openvdb.h>

int main(int argc, char** argv) {
    ::testing::InitGoogleTest(&argc, argv);
    openvdb::initialize();
    return RUN_ALL_TESTS();
}
