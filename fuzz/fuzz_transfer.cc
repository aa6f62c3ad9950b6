// SPDX-License-Identifier: Apache-2.0
/// @file fuzz/fuzz_transfer.cc
/// @brief libFuzzer target: the transfer-function JSON parser (render::TransferFunction::
/// fromJson), then prepare() and one colour/opacity lookup, as a render would.
#include <string>

#include "fuzz/fuzz_common.h"
#include "render/transfer.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    const std::string text(reinterpret_cast<const char*>(data), size);
    curvflow::fuzz::expectOnlyTypedErrors([&] {
        curvflow::render::TransferFunction tf = curvflow::render::TransferFunction::fromJson(text);
        tf.prepare(0.1, 0.05, 0.1);
        curvflow::curvature::MeasureValues m{};
        (void)tf.color(m);
        (void)tf.opacity(m);
        (void)tf.toJson();
    });
    return 0;
}
