// SPDX-License-Identifier: Apache-2.0
/// @file curvature/probe.cc
/// @brief Separable convolution probe (paper Sec. 4): per-axis weights, an S^3 neighbourhood
/// fetched from the leaf buffers once per cell, contractions z -> y -> x, chain rule to world.
///
/// Multiply-adds per probe (S = support, D = kernel degree), the arithmetic limit quoted in
/// docs/benchmarks/probe.md:
///   weights: 3 axes x (value + d1 + d2 as needed) x S x D       (Horner)
///   Need::Value:    S^3 + S^2 + S
///   Need::Gradient: 2 S^3 + 3 S^2 + 4 S
///   Need::Hessian:  3 S^3 + 6 S^2 + 10 S
/// For S = 4 (cubic, D = 3): Hessian 328 + weights 108 = 436 multiply-adds; then 3 + 27 more
/// for the chain rule g = J^T g_i (when the map is not a pure scale), H = J^T H_i J.
#include "curvature/probe.h"

#include <Eigen/LU>

#include <cmath>

#include "curvature/util/error.h"

namespace curvflow::curvature {

namespace {

/// worldFromIndex of a grid as (A, t): xWorld = A xIndex + t. @throw ConfigError if not affine
void affineOf(const openvdb::FloatGrid& grid, Eigen::Matrix3d& A, Eigen::Vector3d& t) {
    const openvdb::math::Transform& xform = grid.transform();
    CF_CHECK(ConfigError, xform.isLinear(), "grid '", grid.getName(),
             "': the probe needs an affine index-to-world map, got map type '", xform.mapType(),
             "' [hint: resample onto a linear transform]");
    const openvdb::math::AffineMap::Ptr affine = xform.baseMap()->getAffineMap();
    const openvdb::math::Mat4d m = affine->getMat4();  // row-vector convention: w = i * m
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) A(r, c) = m(c, r);
        t[r] = m(3, r);
    }
    CF_CHECK(ConfigError, std::abs(A.determinant()) > 0.0, "grid '", grid.getName(),
             "': singular index-to-world map");
}

}  // namespace

template <int S>
void ProbeT<S>::setTable(WeightTable& table, const Kernel1D& k) {
    const int ks = k.support();
    CF_CHECK(ConfigError, ks <= S && ks % 2 == 0, "kernel '", k.spec(), "' has support ", ks,
             ", more than the probe's ", S);
    CF_CHECK(ConfigError, k.degree() <= kMaxDegree, "kernel '", k.spec(), "' has degree ",
             k.degree(), ", more than the probe's limit ", kMaxDegree);
    table = WeightTable{};
    table.degree = k.degree();
    const int pad = (S - ks) / 2;
    const int n = k.degree() + 1;
    const std::vector<double>& coef = k.coefficients();
    // Kernel1D::weights: weight idx (j = idx - ks/2 + 1) is piece p = ks - 1 - idx at u = t.
    for (int idx = 0; idx < ks; ++idx) {
        const int p = ks - 1 - idx;
        for (int i = 0; i < n; ++i) table.c[i][pad + idx] = coef[static_cast<std::size_t>(p) * n + i];
    }
}

template <int S>
double ProbeT<S>::valueBoundFactor(const WeightTable& table) {
    // Partition of unity: the S weight polynomials sum to the constant 1 (coefficient-wise).
    for (int i = 0; i <= table.degree; ++i) {
        double sum = 0.0;
        for (int j = 0; j < S; ++j) sum += table.c[i][j];
        if (std::abs(sum - (i == 0 ? 1.0 : 0.0)) > 1e-12) return 0.0;
    }
    // l(t) = sum_j |w_j(t)| on [0, 1]: its largest sample on a grid of N + 1 points plus the
    // largest change between grid points (Lipschitz bound sum_j sum_i i |c_ij| over half a
    // grid step) is a rigorous upper bound. The 3D weights are products: L = l^3.
    constexpr int kN = 4096;
    double lip = 0.0;
    for (int i = 1; i <= table.degree; ++i) {
        for (int j = 0; j < S; ++j) lip += i * std::abs(table.c[i][j]);
    }
    double l = 0.0;
    double w[S];
    for (int k = 0; k <= kN; ++k) {
        weights(table, static_cast<double>(k) / kN, w);
        double sum = 0.0;
        for (int j = 0; j < S; ++j) sum += std::abs(w[j]);
        l = std::max(l, sum);
    }
    l += lip * 0.5 / kN;
    return l * l * l;
}

template <int S>
inline void ProbeT<S>::weights(const WeightTable& table, double t, double* w) {
    for (int j = 0; j < S; ++j) w[j] = table.c[table.degree][j];
    for (int i = table.degree - 1; i >= 0; --i) {
        for (int j = 0; j < S; ++j) w[j] = w[j] * t + table.c[i][j];
    }
}

template <int S>
ProbeT<S>::ProbeT(const openvdb::FloatGrid& grid, const FilterSet& filters)
    : mGrid(&grid), mFilters(filters), mAccessor(grid.getConstAccessor()) {
    CF_CHECK(ConfigError, filters.support() <= S, "filter set '", filters.spec(), "' has support ",
             filters.support(), ", more than the probe's ", S);
    setTable(mTable[0], filters.value);
    setTable(mTable[1], filters.d1);
    setTable(mTable[2], filters.d2);
    Eigen::Matrix3d A;
    Eigen::Vector3d t;
    affineOf(grid, A, t);
    mJ = A.inverse();
    mIndexOffset = -(mJ * t);
    for (double& c : mCube) c = 0.0;
}

template <int S>
const typename ProbeT<S>::LeafSlot& ProbeT<S>::leafSlot(const openvdb::Coord& ijk) {
    using LeafT = openvdb::FloatTree::LeafNodeType;
    const openvdb::Coord origin = ijk & ~(LeafT::DIM - 1);
    // a footprint's (at most 2 x 2 x 2) leaves differ in the parity of their leaf indices
    const int k = ((origin[0] >> LeafT::LOG2DIM) & 1) | (((origin[1] >> LeafT::LOG2DIM) & 1) << 1) |
                  (((origin[2] >> LeafT::LOG2DIM) & 1) << 2);
    LeafSlot& slot = mLeafSlots[k];
    if (slot.valid && slot.origin == origin) return slot;
    slot.valid = true;
    slot.origin = origin;
    if (const LeafT* leaf = mAccessor.probeConstLeaf(origin)) {
        slot.data = leaf->buffer().data();
        slot.mask = &leaf->getValueMask();
        slot.dense = slot.mask->isOn();
    } else {
        slot.data = nullptr;
        slot.mask = nullptr;
        slot.on = mAccessor.probeValue(origin, slot.value);
    }
    return slot;
}

template <int S>
void ProbeT<S>::fetch(const openvdb::Coord& lo) {
    using LeafT = openvdb::FloatTree::LeafNodeType;
    constexpr int kDim = LeafT::DIM;  // 8
    static_assert(S <= kDim, "footprint wider than a leaf");
    ++mFetches;
    bool allActive = true;
    // Split the footprint [lo, lo + S) at leaf boundaries: at most two runs per axis.
    int start[3][2], len[3][2], nseg[3];
    for (int a = 0; a < 3; ++a) {
        const int first = lo[a];
        const int firstLeafEnd = (first & ~(kDim - 1)) + kDim;
        if (first + S <= firstLeafEnd) {
            nseg[a] = 1;
            start[a][0] = first;
            len[a][0] = S;
        } else {
            nseg[a] = 2;
            start[a][0] = first;
            len[a][0] = firstLeafEnd - first;
            start[a][1] = firstLeafEnd;
            len[a][1] = S - len[a][0];
        }
    }
    for (int sx = 0; sx < nseg[0]; ++sx) {
        for (int sy = 0; sy < nseg[1]; ++sy) {
            for (int sz = 0; sz < nseg[2]; ++sz) {
                const openvdb::Coord c0(start[0][sx], start[1][sy], start[2][sz]);
                const int x0 = c0[0] - lo[0], y0 = c0[1] - lo[1], z0 = c0[2] - lo[2];
                const int nx = len[0][sx], ny = len[1][sy], nz = len[2][sz];
                const LeafSlot& slot = leafSlot(c0);
                if (slot.data) {
                    const float* data = slot.data;
                    const auto& mask = *slot.mask;
                    const bool dense = slot.dense;
                    for (int x = 0; x < nx; ++x) {
                        for (int y = 0; y < ny; ++y) {
                            const openvdb::Index base = LeafT::coordToOffset(
                                openvdb::Coord(c0[0] + x, c0[1] + y, c0[2]));
                            double* dst = mCube + ((x0 + x) * S + (y0 + y)) * S + z0;
                            for (int z = 0; z < nz; ++z) dst[z] = data[base + z];
                            if (!dense) {
                                // the z-run's nz bits lie in one byte of the mask: the
                                // leaf row (x, y) is bits [8 (8x + y), 8 (8x + y) + 8)
                                const unsigned row =
                                    mask.template getWord<std::uint8_t>(base >> 3);
                                const unsigned bits = ((1u << nz) - 1u) << (base & 7u);
                                allActive &= (row & bits) == bits;
                            }
                        }
                    }
                } else {
                    // a tile or the background: one value for the whole run
                    const float value = slot.value;
                    allActive &= slot.on;
                    for (int x = 0; x < nx; ++x) {
                        for (int y = 0; y < ny; ++y) {
                            double* dst = mCube + ((x0 + x) * S + (y0 + y)) * S + z0;
                            for (int z = 0; z < nz; ++z) dst[z] = value;
                        }
                    }
                }
            }
        }
    }
    mCubeAllActive = allActive;
    mCubeRangeValid = false;
    mCachedLo = lo;
}

template <int S>
bool ProbeT<S>::cellValueBounds(const Eigen::Vector3d& xIndex, double& lo, double& hi,
                                std::uint32_t& flags) {
    constexpr double kFar = 1e9;
    if (valueAbsWeightSum() <= 0.0 ||
        !(std::abs(xIndex[0]) < kFar && std::abs(xIndex[1]) < kFar && std::abs(xIndex[2]) < kFar)) {
        return false;
    }
    const openvdb::Coord c(static_cast<int>(std::floor(xIndex[0])) - S / 2 + 1,
                           static_cast<int>(std::floor(xIndex[1])) - S / 2 + 1,
                           static_cast<int>(std::floor(xIndex[2])) - S / 2 + 1);
    if (c != mCachedLo) fetch(c);
    flags = mCubeAllActive ? kProbeOk : kOutsideBand;
    if (!mCubeRangeValid) {
        double m = mCube[0], M = mCube[0];
        bool nan = false;
        for (double v : mCube) {
            m = std::min(m, v);
            M = std::max(M, v);
            nan |= std::isnan(v);
        }
        mCubeMin = m;
        mCubeMax = M;
        mCubeHasNaN = nan;
        mCubeRangeValid = true;
    }
    if (mCubeHasNaN) return false;
    const double mid = 0.5 * (mCubeMin + mCubeMax);
    const double half = 0.5 * (mCubeMax - mCubeMin) * mValueL1;
    lo = mid - half;
    hi = mid + half;
    return true;
}

template <int S>
Sample ProbeT<S>::atIndex(const Eigen::Vector3d& xIndex, Need need) {
    Sample out;
    constexpr double kFar = 1e9;  // beyond any grid: avoids int overflow in floor()
    if (!(std::abs(xIndex[0]) < kFar && std::abs(xIndex[1]) < kFar && std::abs(xIndex[2]) < kFar)) {
        out.flags = kOutsideBand;
        return out;
    }
    // i0 = floor(x), t = x - i0; sample i0 + j has weight k(t - j), j = -S/2+1 .. S/2.
    int i0[3];
    double t[3];
    for (int a = 0; a < 3; ++a) {
        const double f = std::floor(xIndex[a]);
        i0[a] = static_cast<int>(f);
        t[a] = xIndex[a] - f;
    }
    const openvdb::Coord lo(i0[0] - S / 2 + 1, i0[1] - S / 2 + 1, i0[2] - S / 2 + 1);
    if (lo != mCachedLo) fetch(lo);
    if (!mCubeAllActive) out.flags |= kOutsideBand;

    // per-axis weights: w[order][axis][j]
    double w[3][3][S];
    const int maxOrder = static_cast<int>(need);
    for (int o = 0; o <= maxOrder; ++o) {
        for (int a = 0; a < 3; ++a) weights(mTable[o], t[a], w[o][a]);
    }
    const double* wx0 = w[0][0]; const double* wy0 = w[0][1]; const double* wz0 = w[0][2];

    if (need == Need::Value) {
        double zy[S];  // contract z, then y, then x
        for (int x = 0; x < S; ++x) {
            double acc = 0.0;
            for (int y = 0; y < S; ++y) {
                const double* c = mCube + (x * S + y) * S;
                double s = 0.0;
                for (int z = 0; z < S; ++z) s += wz0[z] * c[z];
                acc += wy0[y] * s;
            }
            zy[x] = acc;
        }
        double v = 0.0;
        for (int x = 0; x < S; ++x) v += wx0[x] * zy[x];
        out.value = v;
        return out;
    }

    const double* wx1 = w[1][0]; const double* wy1 = w[1][1]; const double* wz1 = w[1][2];
    double f = 0, fx = 0, fy = 0, fz = 0;
    double fxx = 0, fyy = 0, fzz = 0, fxy = 0, fxz = 0, fyz = 0;
    if (need == Need::Gradient) {
        // z: Z0, Z1 planes; y: Y0Z0, Y1Z0, Y0Z1 lines; x: f, fx, fy, fz
        double y0z0[S], y1z0[S], y0z1[S];
        for (int x = 0; x < S; ++x) {
            double a00 = 0, a10 = 0, a01 = 0;
            for (int y = 0; y < S; ++y) {
                const double* c = mCube + (x * S + y) * S;
                double z0 = 0, z1 = 0;
                for (int z = 0; z < S; ++z) {
                    z0 += wz0[z] * c[z];
                    z1 += wz1[z] * c[z];
                }
                a00 += wy0[y] * z0;
                a10 += wy1[y] * z0;
                a01 += wy0[y] * z1;
            }
            y0z0[x] = a00; y1z0[x] = a10; y0z1[x] = a01;
        }
        for (int x = 0; x < S; ++x) {
            f += wx0[x] * y0z0[x];
            fx += wx1[x] * y0z0[x];
            fy += wx0[x] * y1z0[x];
            fz += wx0[x] * y0z1[x];
        }
    } else {
        const double* wx2 = w[2][0]; const double* wy2 = w[2][1]; const double* wz2 = w[2][2];
        double y0z0[S], y1z0[S], y2z0[S], y0z1[S], y1z1[S], y0z2[S];
        for (int x = 0; x < S; ++x) {
            double a00 = 0, a10 = 0, a20 = 0, a01 = 0, a11 = 0, a02 = 0;
            for (int y = 0; y < S; ++y) {
                const double* c = mCube + (x * S + y) * S;
                double z0 = 0, z1 = 0, z2 = 0;
                for (int z = 0; z < S; ++z) {
                    z0 += wz0[z] * c[z];
                    z1 += wz1[z] * c[z];
                    z2 += wz2[z] * c[z];
                }
                a00 += wy0[y] * z0;
                a10 += wy1[y] * z0;
                a20 += wy2[y] * z0;
                a01 += wy0[y] * z1;
                a11 += wy1[y] * z1;
                a02 += wy0[y] * z2;
            }
            y0z0[x] = a00; y1z0[x] = a10; y2z0[x] = a20;
            y0z1[x] = a01; y1z1[x] = a11; y0z2[x] = a02;
        }
        for (int x = 0; x < S; ++x) {
            f += wx0[x] * y0z0[x];
            fx += wx1[x] * y0z0[x];
            fxx += wx2[x] * y0z0[x];
            fy += wx0[x] * y1z0[x];
            fxy += wx1[x] * y1z0[x];
            fyy += wx0[x] * y2z0[x];
            fz += wx0[x] * y0z1[x];
            fxz += wx1[x] * y0z1[x];
            fyz += wx0[x] * y1z1[x];
            fzz += wx0[x] * y0z2[x];
        }
    }
    out.value = f;
    // chain rule to world: g_w = J^T g_i, H_w = J^T H_i J  (J = d(index)/d(world))
    if (mJ(0, 1) == 0.0 && mJ(0, 2) == 0.0 && mJ(1, 0) == 0.0 && mJ(1, 2) == 0.0 &&
        mJ(2, 0) == 0.0 && mJ(2, 1) == 0.0) {
        // axis-aligned voxels (scale maps, the common case): J diagonal, 9 + 6 multiplies
        const double jx = mJ(0, 0), jy = mJ(1, 1), jz = mJ(2, 2);
        out.gradient = Eigen::Vector3d(jx * fx, jy * fy, jz * fz);
        if (need == Need::Hessian) {
            const double hxy = jx * jy * fxy, hxz = jx * jz * fxz, hyz = jy * jz * fyz;
            out.hessian << jx * jx * fxx, hxy, hxz, hxy, jy * jy * fyy, hyz, hxz, hyz, jz * jz * fzz;
        }
    } else {
        const Eigen::Vector3d gi(fx, fy, fz);
        out.gradient.noalias() = mJ.transpose() * gi;
        if (need == Need::Hessian) {
            Eigen::Matrix3d Hi;
            Hi << fxx, fxy, fxz, fxy, fyy, fyz, fxz, fyz, fzz;
            out.hessian.noalias() = mJ.transpose() * Hi * mJ;
        }
    }
    if (!(out.gradient.squaredNorm() > mGradientThreshold * mGradientThreshold)) {
        out.flags |= kSmallGradient;
    }
    return out;
}

template <int S>
Sample ProbeT<S>::atWorld(const Eigen::Vector3d& xWorld, Need need) {
    return atIndex(mJ * xWorld + mIndexOffset, need);
}

template class ProbeT<2>;
template class ProbeT<4>;
template class ProbeT<6>;
template class ProbeT<8>;

namespace {
using ProbeVariant = std::variant<ProbeT<2>, ProbeT<4>, ProbeT<6>, ProbeT<8>>;
ProbeVariant makeProbe(const openvdb::FloatGrid& grid, const FilterSet& filters) {
    const int s = filters.support();
    if (s <= 2) return ProbeVariant(std::in_place_type<ProbeT<2>>, grid, filters);
    if (s <= 4) return ProbeVariant(std::in_place_type<ProbeT<4>>, grid, filters);
    if (s <= 6) return ProbeVariant(std::in_place_type<ProbeT<6>>, grid, filters);
    if (s <= 8) return ProbeVariant(std::in_place_type<ProbeT<8>>, grid, filters);
    throw ConfigError(detail::concat("filter set '", filters.spec(), "' has support ", s,
                                     "; the probe supports at most 8"));
}
}  // namespace

Probe::Probe(const openvdb::FloatGrid& grid, const FilterSet& filters)
    : mProbe(makeProbe(grid, filters)) {}

int Probe::support() const {
    return std::visit([](const auto& p) { return p.support(); }, mProbe);
}

}  // namespace curvflow::curvature
