// SPDX-License-Identifier: Apache-2.0
/// @file levelset/normal_diffusion_kernels.h
/// @brief Internal: the vector kernels of the normal-map flow (normal_diffusion_flow.cc) on
/// the band's rows (band_layout.h).
///
/// Each kernel is written once in normal_diffusion_kernels.cc as a template over the lanes
/// of curvature/util/lanes.h (eight floats: one row; four doubles: half a row) and
/// instantiated twice, plainly and for AVX2. Both perform the same IEEE operations in the
/// same order (that source is compiled with -ffp-contract=off, and no kernel uses a fused
/// multiply-add), so they give the same bits; flowKernels() hands out one set. A kernel
/// works on a range [b, e) of rows (any range: row 0 is processed like any other, as an
/// empty row), so that the caller may split the rows into blocks across threads.
#pragma once

#include <cstddef>
#include <cstdint>

#include "curvature/util/big_buffer.h"
#include "curvature/util/simd.h"
#include "levelset/band_layout.h"
#include "levelset/band_update.h"

namespace curvflow::levelset::detail {

/// Explicit normal-diffusion sub-step in index units: dt = 1/8 voxel^2 < 1/6 (stability).
constexpr float kNormalDt = 0.125f;

/// A vector field on the band's rows, one array per component.
struct NormalField {
    BigVector<float> x, y, z;
    void resize(std::size_t n) {
        x.resize(n);
        y.resize(n);
        z.resize(n);
    }
    std::size_t size() const { return x.size(); }
    const float* operator[](int a) const {
        return a == 0 ? x.data() : a == 1 ? y.data() : z.data();
    }
    float* operator[](int a) { return a == 0 ? x.data() : a == 1 ? y.data() : z.data(); }
};

/// Where the normals kernel writes (fields on the band's rows).
struct NormalsOut {
    NormalField* n;     ///< N0 = grad phi / |grad phi| (0 where |grad phi| is 0 or not finite)
    float* normGrad;    ///< |grad phi| (world units), 0 there too
    NormalField* grad;  ///< grad phi (index units, as floats); null: not wanted
};

/// The refit's inputs (fields on the band's rows) and where it writes.
struct RefitArgs {
    const BandRows* band;
    const InnerBand* inner;
    float* phi;  ///< phi: the new values go there, and into the leaf buffers
    const float *divNow, *divTarget, *normGrad;
    const float *g, *kappaC;  ///< "aniso": the odd-even damping's terms; null: none
    double dt, dx;
    double ripple;  ///< the damping acts where |phi| < ripple (world units)
};

/// One instantiation of every kernel of the flow. Fields are on the band's rows (BandRows);
/// the normals and the weights kernels work on band rows [b, e), the others on the inner
/// band's rows, entries [b, e) of InnerBand::rows, and the refit on inner voxels [lo, hi).
struct FlowKernels {
    /// N0, |grad phi| (world units: invDx = 1/dx) and, optionally, grad phi from phi, the
    /// gradient by central differences in doubles (one-sided at the band's edge).
    void (*normals)(const BandRows& band, const float* phi, double invDx, const NormalsOut& out,
                    std::size_t b, std::size_t e);
    /// The weights of one explicit diffusion sub-step from the conductance g (null: 1),
    /// 32 floats per row: w_c, then the +x, +y, +z faces' w_f (the -x, -y, -z weights of a
    /// row are the +x, +y, +z weights of the rows before it, so every row gets its weights:
    /// +0 on the faces of rows without an inner voxel).
    void (*weights)(const BandRows& band, const InnerBand& inner, const float* g, float* w,
                    std::size_t b, std::size_t e);
    /// One explicit sub-step of dN/dt = div(g grad N) with the weights w, N renormalised:
    /// n into out.
    void (*diffuse)(const BandRows& band, const InnerBand& inner, const float* w,
                    const NormalField& n, NormalField& out, std::size_t b, std::size_t e);
    /// The Perona-Malik conductance g = exp(-v^2 inv2mu2) of the normals n.
    void (*conductance)(const BandRows& band, const InnerBand& inner, const NormalField& n,
                        float inv2mu2, float* g, std::size_t b, std::size_t e);
    /// div n (1/world units: invDx = 1/dx) by central differences.
    void (*divergence)(const BandRows& band, const InnerBand& inner, const NormalField& n,
                       float invDx, float* div, std::size_t b, std::size_t e);
    /// The compact curvature kappa_c (1/world units) where |phi| < limit, 0 elsewhere, from
    /// phi and grad phi (NormalsOut::grad).
    void (*compactCurvature)(const BandRows& band, const InnerBand& inner, const float* phi,
                             const NormalField& grad, float limit, float invDx, float* kappa,
                             std::size_t b, std::size_t e);
    /// The refit of the inner voxels with inner index in [lo, hi), with their change
    /// statistics added to `sums` voxel by voxel in inner order.
    void (*refit)(const RefitArgs& args, std::size_t lo, std::size_t hi, ChangeSums& sums);
};

/// The kernels instantiated for `isa` (simd::Isa::Avx2 only where the CPU has it).
const FlowKernels& flowKernels(simd::Isa isa);

}  // namespace curvflow::levelset::detail
