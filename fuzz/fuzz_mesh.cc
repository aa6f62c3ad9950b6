// SPDX-License-Identifier: Apache-2.0
/// @file fuzz/fuzz_mesh.cc
/// @brief libFuzzer target: levelset::readMesh (OBJ, PLY, OFF) from memory. The first byte
/// picks the format (o, p, f; else sniffed from the text: "ply", "OFF", otherwise OBJ).
#include <sstream>
#include <string>

#include "fuzz/fuzz_common.h"
#include "levelset/scenes.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    std::string bytes(reinterpret_cast<const char*>(data), size);
    std::string format = "obj";
    if (bytes.rfind("ply", 0) == 0) format = "ply";
    else if (bytes.rfind("OFF", 0) == 0) format = "off";
    std::istringstream in(bytes);
    curvflow::fuzz::expectOnlyTypedErrors(
        [&] { curvflow::levelset::readMesh(in, format, "fuzz." + format); });
    return 0;
}
