// SPDX-License-Identifier: Apache-2.0
/// @file fuzz/fuzz_nrrd.cc
/// @brief libFuzzer target: curvature::readNrrdVolume (and the header reader) on any bytes.
#include <openvdb/openvdb.h>

#include "curvature/volume_io.h"
#include "fuzz/fuzz_common.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
    openvdb::initialize();
    return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    const auto path = curvflow::fuzz::writeInput(data, size, ".nrrd");
    curvflow::fuzz::expectOnlyTypedErrors([&] { curvflow::curvature::readNrrdHeader(path); });
    curvflow::fuzz::expectOnlyTypedErrors([&] { curvflow::curvature::readNrrdVolume(path); });
    return 0;
}
