// SPDX-License-Identifier: Apache-2.0
#include "experiments/common/crease_network.h"

#include <openvdb/tree/LeafManager.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <unordered_map>

#include "curvature/geometry.h"
#include "curvature/probe.h"
#include "curvature/util/error.h"

namespace curvflow::experiments {

namespace {

struct ShellVoxel {
    openvdb::Coord ijk;
    double weight;   // area weight, world units^2
    double kTVoxel;  // total curvature, 1/voxel
};

struct CoordHash {
    std::size_t operator()(const openvdb::Coord& c) const {
        return static_cast<std::size_t>(c.hash<20>());
    }
};

/// Union-find with path halving; union by index keeps the result independent of visit order.
struct DisjointSets {
    std::vector<int> parent;
    explicit DisjointSets(std::size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
    int find(int i) {
        while (parent[i] != i) i = parent[i] = parent[parent[i]];
        return i;
    }
    void unite(int a, int b) {
        a = find(a);
        b = find(b);
        if (a != b) parent[std::max(a, b)] = std::min(a, b);
    }
};

}  // namespace

CreaseNetwork measureCreaseNetwork(const openvdb::FloatGrid& phi,
                                   const CreaseNetworkOptions& options) {
    CF_CHECK(ConfigError, phi.hasUniformVoxels(), "grid '", phi.getName(),
             "': the crease network needs cubic voxels");
    CF_CHECK(ConfigError, options.thresholdPerVoxel > 0 && options.shellVoxels > 0,
             "crease network: threshold and shell width must be positive");
    const double dx = phi.voxelSize()[0];
    const double eps = options.shellVoxels * dx;
    const curvature::FilterSet filters = curvature::FilterSet::fromSpec(options.filters);

    using TreeT = openvdb::FloatTree;
    openvdb::tree::LeafManager<const TreeT> leaves(phi.tree());
    std::vector<std::vector<ShellVoxel>> perLeaf(leaves.leafCount());
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.leafCount()),
                      [&](const tbb::blocked_range<std::size_t>& range) {
        curvature::Probe probe(phi, filters);
        probe.visit([&](auto& p) {
            for (std::size_t n = range.begin(); n != range.end(); ++n) {
                for (auto it = leaves.leaf(n).cbeginValueOn(); it; ++it) {
                    const double v = *it;
                    if (!(std::abs(v) < eps)) continue;
                    const openvdb::Coord ijk = it.getCoord();
                    const Eigen::Vector3d xi(ijk.x(), ijk.y(), ijk.z());
                    // project onto the surface along the gradient (index space: phi/dx voxels)
                    const curvature::Sample s0 = p.atIndex(xi, curvature::Need::Gradient);
                    if (s0.flags & curvature::kSmallGradient) continue;
                    const Eigen::Vector3d gi = s0.gradient * dx;  // index-space gradient
                    // Newton step to phi = 0: phi (world) / |g_index|^2 * g_index, in voxels
                    const Eigen::Vector3d xs = xi - s0.value * gi / gi.squaredNorm();
                    const curvature::Sample s = p.atIndex(xs, curvature::Need::Hessian);
                    const curvature::Curvature c = curvature::curvatureFromDerivatives(
                        s.gradient, s.hessian, curvature::Inside::Lower);
                    if (!c.valid) continue;
                    const double delta = (1.0 + std::cos(M_PI * v / eps)) / (2.0 * eps);
                    perLeaf[n].push_back({ijk, dx * dx * dx * s0.gradient.norm() * delta,
                                          c.total() * dx});
                }
            }
        });
    });

    CreaseNetwork out;
    std::vector<openvdb::Coord> crease;
    for (const auto& leaf : perLeaf) {  // leaf order: deterministic sums
        for (const ShellVoxel& s : leaf) {
            ++out.shellVoxels;
            out.area += s.weight;
            out.maxTotalPerVoxel = std::max(out.maxTotalPerVoxel, s.kTVoxel);
            if (s.kTVoxel > options.thresholdPerVoxel) {
                out.creaseArea += s.weight;
                crease.push_back(s.ijk);
            }
        }
    }
    out.creaseVoxels = crease.size();
    out.areaFraction = out.area > 0 ? out.creaseArea / out.area : 0.0;

    std::unordered_map<openvdb::Coord, int, CoordHash> index;
    index.reserve(crease.size() * 2);
    for (std::size_t i = 0; i < crease.size(); ++i) index.emplace(crease[i], static_cast<int>(i));
    DisjointSets sets(crease.size());
    for (std::size_t i = 0; i < crease.size(); ++i) {
        for (int dxo = -1; dxo <= 1; ++dxo)
            for (int dyo = -1; dyo <= 1; ++dyo)
                for (int dzo = -1; dzo <= 1; ++dzo) {
                    const auto it = index.find(crease[i].offsetBy(dxo, dyo, dzo));
                    if (it != index.end()) sets.unite(static_cast<int>(i), it->second);
                }
    }
    std::unordered_map<int, std::size_t> sizes;
    for (std::size_t i = 0; i < crease.size(); ++i) ++sizes[sets.find(static_cast<int>(i))];
    for (const auto& [root, size] : sizes) {
        if (size >= options.minComponentVoxels) out.componentSizes.push_back(size);
    }
    std::sort(out.componentSizes.rbegin(), out.componentSizes.rend());
    out.components = static_cast<int>(out.componentSizes.size());
    return out;
}

}  // namespace curvflow::experiments
