// SPDX-License-Identifier: Apache-2.0
#include "experiments/common/isosurface_stats.h"

#include <openvdb/tree/LeafManager.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>

#include "curvature/probe.h"
#include "curvature/util/error.h"

namespace curvflow::experiments {

namespace {
struct ShellSample {
    double weight, flowline, mean;
    bool outside;
};
}  // namespace

std::vector<IsosurfaceStats> measureIsosurfaces(const openvdb::FloatGrid& volume,
                                                const std::vector<double>& isovalues,
                                                const IsosurfaceStatsOptions& options) {
    CF_CHECK(ConfigError, !isovalues.empty(), "isosurface statistics: no isovalues");
    CF_CHECK(ConfigError, options.shellVoxels > 0, "isosurface statistics: shell must be > 0");
    const curvature::FilterSet filters = curvature::FilterSet::fromSpec(options.filters);
    const openvdb::Vec3d vs = volume.voxelSize();
    const double eps = options.shellVoxels * std::max({vs[0], vs[1], vs[2]});
    const double voxelVolume = volume.transform().voxelVolume();
    const std::size_t nIso = isovalues.size();

    openvdb::tree::LeafManager<const openvdb::FloatTree> leaves(volume.tree());
    // per leaf, per isovalue: the shell samples (merged in leaf order: deterministic)
    std::vector<std::vector<std::vector<ShellSample>>> perLeaf(
        leaves.leafCount(), std::vector<std::vector<ShellSample>>(nIso));
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.leafCount()),
                      [&](const tbb::blocked_range<std::size_t>& range) {
        curvature::Probe probe(volume, filters);
        probe.visit([&](auto& p) {
            const Eigen::Matrix3d& J = p.indexFromWorldJacobian();
            for (std::size_t n = range.begin(); n != range.end(); ++n) {
                for (auto it = leaves.leaf(n).cbeginValueOn(); it; ++it) {
                    const openvdb::Coord ijk = it.getCoord();
                    const Eigen::Vector3d xi(ijk.x(), ijk.y(), ijk.z());
                    const curvature::Sample s0 = p.atIndex(xi, curvature::Need::Gradient);
                    const double gm = s0.gradient.norm();
                    if (!(gm > options.gradientThreshold)) continue;
                    for (std::size_t k = 0; k < nIso; ++k) {
                        const double d = (s0.value - isovalues[k]) / gm;
                        if (!(std::abs(d) < eps)) continue;
                        // x_s = x - d g/|g| in world, i.e. index offset J (d g/|g|)
                        const Eigen::Vector3d xs = xi - J * (d * s0.gradient / gm);
                        const curvature::Sample s = p.atIndex(xs, curvature::Need::Hessian);
                        curvature::CurvatureOptions co;
                        co.flowline = true;
                        co.gradientThreshold = options.gradientThreshold;
                        const curvature::Curvature c = curvature::curvatureFromDerivatives(
                            s.gradient, s.hessian, options.inside, co);
                        if (!c.valid) continue;
                        const double w = voxelVolume * (1.0 + std::cos(M_PI * d / eps)) / (2.0 * eps);
                        perLeaf[n][k].push_back(
                            {w, c.kFlow, c.mean(), (s.flags & curvature::kOutsideBand) != 0});
                    }
                }
            }
        });
    });

    std::vector<IsosurfaceStats> out(nIso);
    std::vector<ShellSample> all;
    for (std::size_t k = 0; k < nIso; ++k) {
        all.clear();
        for (const auto& leaf : perLeaf) all.insert(all.end(), leaf[k].begin(), leaf[k].end());
        IsosurfaceStats& st = out[k];
        st.isovalue = isovalues[k];
        st.samples = all.size();
        double wf = 0, wm = 0, above = 0;
        for (const ShellSample& s : all) {
            st.area += s.weight;
            wf += s.weight * s.flowline;
            wm += s.weight * s.mean;
            if (s.flowline > options.flowlineThreshold) above += s.weight;
            st.outsideBand += s.outside ? 1 : 0;
        }
        if (st.area > 0) {
            st.flowlineMean = wf / st.area;
            st.meanCurvatureMean = wm / st.area;
            st.fractionAbove = above / st.area;
            // weighted 95th percentile (stable sort: ties keep leaf order)
            std::stable_sort(all.begin(), all.end(), [](const ShellSample& a, const ShellSample& b) {
                return a.flowline < b.flowline;
            });
            double cum = 0;
            st.flowlineP95 = all.back().flowline;
            for (const ShellSample& s : all) {
                cum += s.weight;
                if (cum >= 0.95 * st.area) {
                    st.flowlineP95 = s.flowline;
                    break;
                }
            }
        }
    }
    return out;
}

}  // namespace curvflow::experiments
