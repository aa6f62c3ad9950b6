// SPDX-License-Identifier: Apache-2.0
// The run-time SIMD switch (curvature/util/simd.h): every kernel test that compares its plain
// and AVX2 instantiations relies on it.
#include <gtest/gtest.h>

#include "curvature/util/error.h"
#include "curvature/util/simd.h"

namespace curvflow::simd {
namespace {

TEST(Simd, ScopedIsaLowersAndRestores) {
    const Isa before = active();
    {
        ScopedIsa scalar(Isa::Scalar);
        EXPECT_EQ(active(), Isa::Scalar);
        EXPECT_FALSE(avx2());
        {
            ScopedIsa best(cpuBest());
            EXPECT_EQ(active(), cpuBest());
        }
        EXPECT_EQ(active(), Isa::Scalar);
    }
    EXPECT_EQ(active(), before);
}

TEST(Simd, SetActiveIsClampedToTheCpu) {
    ScopedIsa restore(active());
    setActive(Isa::Avx2);
    EXPECT_EQ(active(), cpuBest());  // AVX2 only where the CPU has it
    setActive(Isa::Scalar);
    EXPECT_EQ(active(), Isa::Scalar);
}

TEST(Simd, NamesParseBack) {
    EXPECT_EQ(parse("scalar"), Isa::Scalar);
    EXPECT_EQ(parse("avx2"), Isa::Avx2);
    EXPECT_EQ(parse("auto"), cpuBest());
    EXPECT_EQ(parse(name(Isa::Scalar)), Isa::Scalar);
    EXPECT_EQ(parse(name(Isa::Avx2)), Isa::Avx2);
    try {
        parse("sse9", "--simd");
        FAIL() << "no error";
    } catch (const ConfigError& e) {
        EXPECT_NE(std::string(e.what()).find("--simd 'sse9'"), std::string::npos) << e.what();
    }
}

}  // namespace
}  // namespace curvflow::simd
