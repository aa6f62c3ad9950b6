// SPDX-License-Identifier: Apache-2.0
/// @file experiments/main.cc
/// @brief `curvflow`: one program, one subcommand per capability (experiments/cli/cli.h).
#include <cstdlib>  // defines __GLIBC__ on glibc
#if defined(__GLIBC__)
#include <malloc.h>
#endif

#include "experiments/cli/cli.h"

namespace {
/// Keep freed heap memory for reuse instead of returning it to the kernel at once: the
/// level-set steps allocate and free tracker buffers of a few MB every iteration, and memory
/// handed back and asked for again costs a page fault per 4 KiB page each time.
void keepFreedMemory() {
#if defined(__GLIBC__)
    mallopt(M_TRIM_THRESHOLD, 512 << 20);
    mallopt(M_TOP_PAD, 16 << 20);
    mallopt(M_MMAP_THRESHOLD, 64 << 20);
#endif
}
}  // namespace

int main(int argc, char** argv) {
    keepFreedMemory();
    curvflow::experiments::CommandLine commandLine;
    return commandLine.run(argc, argv);
}
