// SPDX-License-Identifier: Apache-2.0
#include "levelset/surface_measures.h"

#include <openvdb/math/Stencils.h>
#include <openvdb/tree/LeafManager.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <cmath>
#include <vector>

namespace curvflow::levelset {

namespace {
struct LeafSums {
    double area = 0, xdotn = 0, energy = 0, kappa = 0;
    std::size_t band = 0, interface = 0;
    bool finite = true;
};
}  // namespace

SurfaceMeasures measureSurface(const openvdb::FloatGrid& phi, bool threaded) {
    using LeafManager = openvdb::tree::LeafManager<const openvdb::FloatTree>;
    LeafManager leafs(phi.tree());
    std::vector<LeafSums> sums(leafs.leafCount());
    const double dx = phi.voxelSize()[0], dx3 = dx * dx * dx;
    const double eps = 1.5 * dx;  // smeared-delta half-width
    const double kPi = 3.14159265358979323846;
    const openvdb::math::Transform& xform = phi.transform();

    auto body = [&](const tbb::blocked_range<std::size_t>& r) {
        openvdb::math::CurvatureStencil<openvdb::FloatGrid> stencil(phi);
        for (std::size_t n = r.begin(); n != r.end(); ++n) {
            LeafSums s;
            for (auto it = leafs.leaf(n).cbeginValueOn(); it; ++it) {
                ++s.band;
                const double p = *it;
                if (!std::isfinite(p)) { s.finite = false; continue; }
                if (std::abs(p) < dx) ++s.interface;
                if (std::abs(p) >= eps) continue;
                stencil.moveTo(it.getCoord(), *it);
                const openvdb::Vec3d g = stencil.gradient();
                const double gn = g.length();
                if (!(gn > 0.0) || !std::isfinite(gn)) continue;
                // Smeared delta: (1 + cos(pi phi / eps)) / (2 eps); dA = delta |grad phi| dV.
                const double w = (1.0 + std::cos(kPi * p / eps)) / (2.0 * eps) * dx3;
                float mean = 0.f, gauss = 0.f;
                stencil.curvatures(mean, gauss);
                const double kappa = 2.0 * mean;
                const double kT2 = std::max(0.0, kappa * kappa - 2.0 * gauss);
                const openvdb::Vec3d x = xform.indexToWorld(it.getCoord());
                if (!std::isfinite(kT2)) { s.finite = false; continue; }
                s.area += w * gn;
                s.xdotn += w * x.dot(g);
                s.energy += w * gn * kT2;
                s.kappa += w * gn * kappa;
            }
            sums[n] = s;
        }
    };
    const tbb::blocked_range<std::size_t> range(0, leafs.leafCount(), 8);
    if (threaded) tbb::parallel_for(range, body); else body(range);

    SurfaceMeasures m;
    double kappaSum = 0.0, xdotn = 0.0;
    for (const LeafSums& s : sums) {  // leaf order: thread-count independent
        m.area += s.area;
        xdotn += s.xdotn;
        m.energy += s.energy;
        kappaSum += s.kappa;
        m.bandVoxels += s.band;
        m.interfaceVoxels += s.interface;
        m.finite = m.finite && s.finite;
    }
    m.volume = xdotn / 3.0;  // divergence theorem: V = (1/3) integral of x.n dA
    m.meanKappa = m.area > 0.0 ? kappaSum / m.area : 0.0;
    return m;
}

}  // namespace curvflow::levelset
