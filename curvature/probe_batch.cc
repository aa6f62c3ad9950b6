// SPDX-License-Identifier: Apache-2.0
#include "curvature/probe_batch.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

namespace curvflow::curvature {

int tableColumns(const MeasureSet& set) {
    int c = 1;
    for (Measure m : set.askedList()) c += componentCount(m);
    return c;
}

std::vector<std::string> tableColumnNames(const MeasureSet& set) {
    std::vector<std::string> out;
    for (Measure m : set.askedList()) {
        for (const std::string& c : columnNames(m)) out.push_back(c);
    }
    out.push_back("flags");
    return out;
}

void measureTable(const openvdb::FloatGrid& grid, const FilterSet& filters, const MeasureSet& set,
                  Inside inside, const Eigen::Vector3d* pointsWorld, std::size_t count,
                  double* table, const Eigen::Vector3d& view, const EvaluateOptions& options,
                  std::size_t grain) {
    { Probe check(grid, filters); }  // throw here, on the calling thread, if unusable
    const Need need = set.maxNeed();
    const std::size_t columns = static_cast<std::size_t>(tableColumns(set));
    const std::vector<Measure>& asked = set.askedList();
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, count, grain),
                      [&](const tbb::blocked_range<std::size_t>& r) {
        Probe probe(grid, filters);
        probe.visit([&](auto& p) {
            p.setGradientThreshold(options.gradientThreshold);
            for (std::size_t i = r.begin(); i != r.end(); ++i) {
                const MeasureValues v = evaluate(p.atWorld(pointsWorld[i], need), set, inside, view,
                                                 options);
                double* row = table + i * columns;
                for (Measure m : asked) {
                    const double* c = v.components(m);
                    for (int k = 0, n = componentCount(m); k < n; ++k) *row++ = c[k];
                }
                *row = static_cast<double>(v.flags);
            }
        });
    });
}

}  // namespace curvflow::curvature
