// SPDX-License-Identifier: Apache-2.0
/// Mean-curvature flow, the second-order baseline: dphi/dt = |grad phi| kappa, kappa = k1 + k2,
/// with OpenVDB's CurvatureStencil (whose "mean" is (k1+k2)/2, hence the factor 2).
#include <openvdb/math/Stencils.h>

#include "levelset/band_update.h"
#include "levelset/flows.h"
#include "levelset/narrow_band.h"

namespace curvflow::levelset::detail {

namespace {
class MeanCurvatureFlow final : public Evolver {
public:
    MeanCurvatureFlow(openvdb::FloatGrid::Ptr phi, const EvolverParams& p)
        : Evolver(std::move(phi), p) {}
    std::string name() const override { return "mcf"; }
    /// Explicit tangential diffusion: dt <= dx^2 / 6 (the step OpenVDB's filter takes).
    double stableDt() const override {
        const double dx = mGrid->voxelSize()[0];
        return dx * dx / 6.0;
    }
    int requiredHalfWidthVoxels() const override { return levelset::requiredHalfWidthVoxels(1); }

protected:
    bool advance(double dt, double& rms, double& maxChange) override {
        using Stencil = openvdb::math::CurvatureStencil<openvdb::FloatGrid>;
        const openvdb::FloatGrid& phi = *mGrid;
        const ChangeSums c = updateBand(
            *mGrid, mParams.threaded, [&phi] { return Stencil(phi); },
            [dt](Stencil& s, const openvdb::Coord& ijk, float v) {
                s.moveTo(ijk, v);
                return dt * 2.0 * double(s.meanCurvatureNormGrad());  // |grad phi| kappa
            });
        rms = c.rms();
        maxChange = c.maxAbs;
        return c.finite;
    }
};
}  // namespace

std::unique_ptr<Evolver> makeMeanCurvatureFlow(openvdb::FloatGrid::Ptr phi,
                                               const EvolverParams& params) {
    return std::make_unique<MeanCurvatureFlow>(std::move(phi), params);
}

}  // namespace curvflow::levelset::detail
