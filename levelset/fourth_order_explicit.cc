// SPDX-License-Identifier: Apache-2.0
/// Direct explicit fourth-order flow, the baseline meant to fail: dphi/dt = -|grad phi|
/// Laplacian(kappa) (surface diffusion; linearised, h_t = -h''''). Its explicit step is
/// bounded by dt <= 2 / (lambda_max(kappa op) lambda_max(Laplacian)) ~ 2 dx^4 / (8 * 12):
/// stableDt() returns the conservative dx^4 / 72 and the flow blows up a few times above.
#include <openvdb/math/Stencils.h>

#include "levelset/band_update.h"
#include "levelset/flows.h"
#include "levelset/narrow_band.h"

namespace curvflow::levelset::detail {

namespace {
class FourthOrderFlow final : public Evolver {
public:
    FourthOrderFlow(openvdb::FloatGrid::Ptr phi, const EvolverParams& p)
        : Evolver(std::move(phi), p) {}
    std::string name() const override { return "fourth"; }
    double stableDt() const override {
        const double dx = mGrid->voxelSize()[0];
        return dx * dx * dx * dx / 72.0;
    }
    /// kappa (radius 1) then its Laplacian (radius 1).
    int requiredHalfWidthVoxels() const override { return levelset::requiredHalfWidthVoxels(2); }

protected:
    bool advance(double dt, double& rms, double& maxChange) override {
        using Stencil = openvdb::math::CurvatureStencil<openvdb::FloatGrid>;
        const openvdb::FloatGrid& phi = *mGrid;
        const double dx = phi.voxelSize()[0], invDx2 = 1.0 / (dx * dx);
        // kappa = k1 + k2 on the band (same topology as phi).
        openvdb::FloatTree kappa(phi.tree(), 0.f, openvdb::TopologyCopy());
        {
            openvdb::tree::LeafManager<openvdb::FloatTree> leafs(kappa);
            forEachLeaf(leafs.leafCount(), mParams.threaded, [&](std::size_t n) {
                Stencil s(phi);
                for (auto it = leafs.leaf(n).beginValueOn(); it; ++it) {
                    s.moveTo(it.getCoord());
                    it.setValue(2.f * s.meanCurvature());
                }
            });
        }
        struct State {
            Stencil s;
            openvdb::tree::ValueAccessor<const openvdb::FloatTree> k;
        };
        const ChangeSums c = updateBand(
            *mGrid, mParams.threaded, [&] { return State{Stencil(phi), {kappa}}; },
            [&](State& st, const openvdb::Coord& ijk, float v) {
                st.s.moveTo(ijk, v);
                const double k0 = st.k.getValue(ijk);
                double lap = 0.0, kn = 0.0;
                for (int a = 0; a < 3; ++a) {
                    for (int sgn = -1; sgn <= 1; sgn += 2) {
                        openvdb::Coord q = ijk;
                        q[a] += sgn;
                        float kq;  // Neumann at the band's edge: a missing neighbour adds 0
                        if (st.k.probeValue(q, kq)) { kn = kq; lap += kn - k0; }
                    }
                }
                return -dt * st.s.gradient().length() * lap * invDx2;
            });
        rms = c.rms();
        maxChange = c.maxAbs;
        return c.finite;
    }
};
}  // namespace

std::unique_ptr<Evolver> makeFourthOrderFlow(openvdb::FloatGrid::Ptr phi,
                                             const EvolverParams& params) {
    return std::make_unique<FourthOrderFlow>(std::move(phi), params);
}

}  // namespace curvflow::levelset::detail
