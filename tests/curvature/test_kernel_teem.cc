// SPDX-License-Identifier: Apache-2.0
// Cross-check of the kernel tables against Kindlmann's Teem (libteem, Debian teem-apps):
// the same kernel by Teem's name, evaluated by Teem, at many points. Skipped when libteem is
// not installed. Teem writes 1/3, 1/6, 1/12, 2/3 as truncated decimals in its tmf kernels,
// so those agree to ~1.3e-8, the others to round-off.
#include <gtest/gtest.h>

#include <dlfcn.h>

#include <cmath>
#include <string>

#include "curvature/kernel.h"

using namespace curvflow::curvature;

namespace {

// Teem 1.12 nrrd.h: NrrdKernel (AIR_STRLEN_SMALL = 129) and nrrdKernelParse.
struct TeemKernel {
    char name[129];
    unsigned int numParm;
    double (*support)(const double* parm);
    double (*integral)(const double* parm);
    float (*eval1_f)(float x, const double* parm);
    void (*evalN_f)(float* f, const float* x, std::size_t N, const double* parm);
    double (*eval1_d)(double x, const double* parm);
    void (*evalN_d)(double* f, const double* x, std::size_t N, const double* parm);
};
using ParseFn = int (*)(const TeemKernel** kernelP, double* parm, const char* str);

ParseFn teemParse() {
    static ParseFn fn = [] {
        for (const char* lib : {"libteem.so.2", "libteem.so.1", "libteem.so"}) {
            if (void* h = dlopen(lib, RTLD_NOW | RTLD_LOCAL)) {
                if (void* sym = dlsym(h, "nrrdKernelParse")) return reinterpret_cast<ParseFn>(sym);
            }
        }
        return static_cast<ParseFn>(nullptr);
    }();
    return fn;
}

/// max |ours - Teem's| over the support (+-0.5) and beyond
double compare(const Kernel1D& ours, const std::string& teemSpec, double* teemHalfSupport) {
    const TeemKernel* tk = nullptr;
    double parm[16];
    for (double& p : parm) p = 0.0;
    EXPECT_EQ(teemParse()(&tk, parm, teemSpec.c_str()), 0) << "Teem cannot parse " << teemSpec;
    if (!tk) return 1e300;
    *teemHalfSupport = tk->support(parm);
    double worst = 0.0;
    const double half = 0.5 * ours.support();
    for (int s = 0; s <= 5000; ++s) {
        const double x = -half - 0.5 + s * (2 * half + 1.0) / 5000.0 + 1e-7;
        worst = std::max(worst, std::fabs(ours(x) - tk->eval1_d(x, parm)));
    }
    return worst;
}

}  // namespace

/// The struct above is Teem 1.12's layout; check it on a kernel we know before trusting it.
static bool teemLayoutMatches() {
    const TeemKernel* tk = nullptr;
    double parm[16] = {0.0};
    if (teemParse()(&tk, parm, "tent") != 0 || !tk) return false;
    return std::string(tk->name) == "tent" && tk->numParm == 1 && parm[0] == 1.0 &&
           tk->support(parm) == 1.0 && tk->eval1_d(0.25, parm) == 0.75;
}

TEST(KernelTeem, SameKernelsAsTeem) {
    // scripts/install-deps installs teem-apps: a missing libteem is a failed setup, not a pass
    if (!teemParse()) FAIL() << "libteem (Debian teem-apps) is not installed: run scripts/install-deps";
    if (!teemLayoutMatches()) FAIL() << "libteem is not Teem 1.12 (NrrdKernel layout differs)";
    int compared = 0;
    for (const std::string& spec : registeredKernelSpecs()) {
        const Kernel1D k = Kernel1D::fromSpec(spec);
        const std::string teem = teemKernelSpec(k);
        if (teem.empty()) continue;
        SCOPED_TRACE(spec + " vs Teem " + teem);
        double halfSupport = 0.0;
        const double diff = compare(k, teem, &halfSupport);
        const bool tmf = spec.rfind("tmf:", 0) == 0;
        EXPECT_LT(diff, tmf ? 2e-8 : 1e-13);
        EXPECT_EQ(halfSupport, 0.5 * k.support());
        ++compared;
    }
    EXPECT_GE(compared, 100);
    // the kernels the probe cross-checks by name
    for (const auto& [ours, teem] : std::vector<std::pair<std::string, std::string>>{
             {"bspline3", "bspln3"}, {"bspline3:d1", "bspln3d"}, {"bspline3:d2", "bspln3dd"},
             {"ctmr", "ctmr"}, {"ctmr:d1", "ctmrd"}, {"ctmr:d2", "ctmrdd"},
             {"c4hexic", "c4hexic"}, {"c4hexic:d1", "c4hexicd"}, {"c4hexic:d2", "c4hexicdd"},
             {"bspline5:d2", "bspln5dd"}, {"bc:1/3,1/3", "cubic:0.3333333333333333,0.3333333333333333"},
             {"tmf:0,3,4", "tmf:0,3,4"}, {"tmf:1,3,4", "tmf:1,3,4"}, {"tmf:2,3,4", "tmf:2,3,4"}}) {
        SCOPED_TRACE(ours);
        double halfSupport = 0.0;
        EXPECT_LT(compare(Kernel1D::fromSpec(ours), teem, &halfSupport), 2e-8);
    }
}
