// SPDX-License-Identifier: Apache-2.0
/// @file fuzz/fuzz_inr.cc
/// @brief libFuzzer target: curvature::readInrVolume on any bytes (plain or gzip: zlib reads both).
#include <openvdb/openvdb.h>

#include "curvature/volume_formats.h"
#include "fuzz/fuzz_common.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
    openvdb::initialize();
    return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    const auto path = curvflow::fuzz::writeInput(data, size, ".inr");
    curvflow::fuzz::expectOnlyTypedErrors([&] { curvflow::curvature::readInrVolume(path); });
    return 0;
}
