// SPDX-License-Identifier: Apache-2.0
/// Total-curvature flow by the normal-map method (Tasdizen, Whitaker, Burchard & Osher 2002;
/// DESIGN.md "Level-set smoothing", steps 1-4):
///   1. N0 = grad phi / |grad phi| on the inner band (interface voxels and neighbours);
///   2. diffuse N on the surface, dN/dt = div(g grad N), keeping |N| = 1. Because phi is a
///      signed distance, N is constant along the normal, so the 3D Laplacian of N equals its
///      surface Laplacian at the interface: a 7-point scheme on the band is the surface
///      diffusion (Neumann at the inner band's edge, consistent with that). Isotropic: g = 1.
///      Anisotropic: g = exp(-(|grad Nr| dx)^2 / (2 mu^2)) on a regularised copy Nr of N0
///      (a few isotropic sub-steps first, Catte et al.), so the conductance sees creases
///      rather than the noise;
///   3. refit phi: dphi/dt = |grad phi| (kappa - div N), with kappa = div N0 by the same
///      central differences as div N: wherever the processing left the normals alone (a clean
///      sphere, a kept crease) the force is exactly zero. "aniso" adds an odd-even damping
///      term g (kappa_c - div N0) within 1.5 voxels of the interface (compactCurvature);
///   4. the base class renormalises phi and rebuilds the band (LevelSetTracker) after every
///      EvolverParams::renormEvery-th iteration, and sooner when the interface has moved
///      towards the band's edge (renormalizationDue()).
///
/// Data layout. Every step works on flat arrays, not on the tree:
/// - FlatBand: all active voxels in leaf order, their six face neighbours and their address
///   in the leaf buffers. Built once per band topology, i.e. after each renormalisation.
/// - InnerBand: the voxels with |phi| < 3.5 voxels, re-selected from phi every iteration,
///   with neighbour indices into itself.
/// A missing neighbour is stored as the voxel's own index, so the sums need no branches: a
/// difference with oneself is zero (no flux), and a one-sided difference is the central
/// formula with weight 1 instead of 1/2.
/// The step is a function of phi alone (which voxels are active, and their values), so a
/// run resumed from a snapshot continues exactly as the uninterrupted run.
#include <openvdb/tree/LeafManager.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <vector>

#include "curvature/util/cpu.h"
#include "levelset/band_update.h"
#include "levelset/flows.h"
#include "levelset/narrow_band.h"

#if CURVFLOW_X86
#include <immintrin.h>
#endif

namespace curvflow::levelset::detail {

namespace {
using openvdb::Coord;
using openvdb::Vec3f;
using Neighbours = std::array<std::int32_t, 6>;  ///< -x, +x, -y, +y, -z, +z

/// Explicit normal-diffusion sub-step in index units: dt = 1/8 voxel^2 < 1/6 (stability).
constexpr float kNormalDt = 0.125f;
/// Inner band (voxels) on which the normals are diffused: |phi| < 3.5. Its edge is a
/// one-sided (zero-flux along the grid axis) boundary, which is wrong for normals that are
/// not axis-aligned; the error diffuses inward by about 1.6 voxels per iteration (10 sub-steps
/// of dx^2/8). With the edge at 2.5 voxels it reached the interface: a clean sphere of radius
/// 16 voxels shrank by 0.009 voxel and roughened to 0.009 voxel RMS in 200 iterations, and a
/// noisy one stalled at 6.6x less error; at 3.5 voxels drift and roughness are 0.0008 and
/// 0.0024 voxel and the noisy sphere keeps improving (10x at 400 iterations). Costs a band of
/// half-width 4 instead of 3.
constexpr float kInnerBand = 3.5f;
/// The band is rebuilt early when a voxel on its edge (one with an inactive neighbour) is
/// nearer the interface than halfWidth - kEdgeMargin voxels: after a renormalisation edge
/// voxels sit at halfWidth - 1 or further, so the interface has moved half a voxel towards
/// the edge since.
constexpr float kEdgeMargin = 1.5f;

/// "aniso" adds g (kappa_c - div N0) to the refit force where |phi| < kRippleBand voxels
/// (see compactCurvature). Farther out the term fought the tracker: with renormalisation every
/// 4th step the energy then jumped by 0.04-0.3 % at each renormalisation; within 1.5 voxels
/// it is monotone.
constexpr double kRippleBand = 1.5;

/// Run body(begin, end) over blocks of [0, n).
template <class BodyT>
void forEachBlock(std::size_t n, bool threaded, const BodyT& body) {
    constexpr std::size_t kBlock = 2048;
    forEachLeaf((n + kBlock - 1) / kBlock, threaded, [&](std::size_t k) {
        body(k * kBlock, std::min(n, (k + 1) * kBlock));
    });
}

/// Every active voxel of phi, flattened in leaf order.
struct FlatBand {
    std::vector<Neighbours> nb;       ///< face neighbours, own index where inactive
    std::vector<float*> value;        ///< where the voxel's value lives in its leaf buffer
    std::vector<std::int32_t> edge;   ///< voxels with at least one inactive neighbour
    std::vector<float> phi;           ///< the values, loaded at each step
    std::size_t leafCount = 0;
    openvdb::Index64 activeVoxels = 0;

    std::size_t size() const { return nb.size(); }
    bool matches(const openvdb::FloatGrid& grid) const {
        return !nb.empty() && grid.tree().leafCount() == leafCount &&
               grid.tree().activeVoxelCount() == activeVoxels;
    }

    void build(openvdb::FloatGrid& grid, bool threaded) {
        using Leaf = openvdb::FloatTree::LeafNodeType;
        constexpr int kDim = int(Leaf::DIM);
        openvdb::tree::LeafManager<openvdb::FloatTree> leafs(grid.tree());
        const std::size_t nLeafs = leafs.leafCount();
        // A voxel's index: its leaf's first index plus the active voxels before it in the
        // leaf (popcount over the value mask's 64-bit words). No index tree is allocated
        // (on this VM a page fault costs ~12 us, so a tree the size of the band costs more
        // than the whole build).
        struct LeafInfo {
            std::int32_t first;
            std::int32_t wordStart[Leaf::NodeMaskType::WORD_COUNT];
            std::uint64_t words[Leaf::NodeMaskType::WORD_COUNT];  // bit i = voxel offset i
            std::int32_t face[6];  // leaf numbers of the face neighbours, -1 where none
        };
        std::vector<LeafInfo> info(nLeafs);
        std::int32_t count = 0;
        for (std::size_t n = 0; n < nLeafs; ++n) {
            const auto& mask = leafs.leaf(n).getValueMask();
            LeafInfo& l = info[n];
            l.first = count;
            std::int32_t c = 0;
            for (openvdb::Index w = 0; w < Leaf::NodeMaskType::WORD_COUNT; ++w) {
                l.words[w] = mask.template getWord<std::uint64_t>(w);
                l.wordStart[w] = c;
                c += std::int32_t(__builtin_popcountll(l.words[w]));
            }
            count += c;
        }
        {
            // Leaf numbers by origin: a sorted list (thousands of leaves, six lookups each).
            std::vector<std::pair<Coord, std::int32_t>> byOrigin(nLeafs);
            for (std::size_t n = 0; n < nLeafs; ++n) {
                byOrigin[n] = {leafs.leaf(n).origin(), std::int32_t(n)};
            }
            auto less = [](const std::pair<Coord, std::int32_t>& a,
                           const std::pair<Coord, std::int32_t>& b) { return a.first < b.first; };
            std::sort(byOrigin.begin(), byOrigin.end(), less);
            forEachLeaf(nLeafs, threaded, [&](std::size_t n) {
                for (int a = 0; a < 3; ++a) {
                    for (int s = 0; s < 2; ++s) {
                        Coord o = leafs.leaf(n).origin();
                        o[a] += s ? kDim : -kDim;
                        const auto it = std::lower_bound(byOrigin.begin(), byOrigin.end(),
                                                         std::make_pair(o, 0), less);
                        info[n].face[2 * a + s] =
                            it != byOrigin.end() && it->first == o ? it->second : -1;
                    }
                }
            });
        }
        auto indexOf = [&](const LeafInfo& l, openvdb::Index pos) -> std::int32_t {
            const std::uint64_t word = l.words[pos >> 6];
            const std::uint64_t bit = std::uint64_t(1) << (pos & 63);
            if (!(word & bit)) return -1;
            return l.first + l.wordStart[pos >> 6] +
                   std::int32_t(__builtin_popcountll(word & (bit - 1)));
        };
        nb.resize(std::size_t(count));
        value.resize(std::size_t(count));
        phi.resize(std::size_t(count));
        leafCount = grid.tree().leafCount();
        activeVoxels = grid.tree().activeVoxelCount();
        constexpr int kStride[3] = {kDim * kDim, kDim, 1};
        forEachLeaf(nLeafs, threaded, [&](std::size_t n) {
            Leaf& leaf = leafs.leaf(n);
            const LeafInfo& l = info[n];
            float* data = leaf.buffer().data();
            std::int32_t i = l.first;
            for (auto it = leaf.cbeginValueOn(); it; ++it, ++i) {
                const openvdb::Index pos = it.pos();
                value[std::size_t(i)] = data + pos;
                const Coord local = Leaf::offsetToLocalCoord(pos);
                Neighbours& out = nb[std::size_t(i)];
                for (int a = 0; a < 3; ++a) {
                    for (int s = 0; s < 2; ++s) {
                        const int c = local[a] + (s ? 1 : -1);
                        std::int32_t j;
                        if (c >= 0 && c < kDim) {
                            j = indexOf(l, openvdb::Index(int(pos) + (s ? kStride[a] : -kStride[a])));
                        } else {
                            const std::int32_t other = l.face[2 * a + s];
                            // wrap to the far side of the neighbouring leaf
                            const int wrapped = int(pos) + (s ? -(kDim - 1) : (kDim - 1)) * kStride[a];
                            j = other >= 0 ? indexOf(info[std::size_t(other)], openvdb::Index(wrapped)) : -1;
                        }
                        out[std::size_t(2 * a + s)] = j >= 0 ? j : i;
                    }
                }
            }
        });
        edge.clear();
        for (std::size_t i = 0; i < std::size_t(count); ++i) {
            const Neighbours& v = nb[i];
            if (std::find(v.begin(), v.end(), std::int32_t(i)) != v.end()) {
                edge.push_back(std::int32_t(i));
            }
        }
    }

    void load(bool threaded) {
        forEachBlock(size(), threaded, [&](std::size_t b, std::size_t e) {
            for (std::size_t i = b; i < e; ++i) phi[i] = *value[i];
        });
    }

    /// Gradient of phi (index units) at voxel i.
    openvdb::Vec3d gradient(std::int32_t i) const {
        const Neighbours& v = nb[std::size_t(i)];
        openvdb::Vec3d g;
        for (int a = 0; a < 3; ++a) {
            const std::int32_t m = v[std::size_t(2 * a)], p = v[std::size_t(2 * a + 1)];
            const double d = double(phi[std::size_t(p)]) - double(phi[std::size_t(m)]);
            g[a] = (m != i && p != i) ? 0.5 * d : d;
        }
        return g;
    }
};

/// The inner band |phi| < kInnerBand voxels as indices into the FlatBand, in its order, with
/// neighbour indices into itself (own index where the neighbour is not in the inner band),
/// one array per face (-x, +x, -y, +y, -z, +z) so that eight voxels' neighbours load at once.
struct InnerBand {
    std::vector<std::int32_t> full;
    std::array<std::vector<std::int32_t>, 6> nb;
    std::vector<std::int32_t> innerOf;  // scratch: FlatBand index -> inner index or -1

    std::size_t size() const { return full.size(); }

    void select(const FlatBand& band, float limit, bool threaded) {
        innerOf.assign(band.size(), -1);
        full.clear();
        for (std::size_t i = 0; i < band.size(); ++i) {
            if (std::abs(band.phi[i]) < limit) {
                innerOf[i] = std::int32_t(full.size());
                full.push_back(std::int32_t(i));
            }
        }
        for (auto& face : nb) face.resize(full.size());
        forEachBlock(full.size(), threaded, [&](std::size_t b, std::size_t e) {
            for (std::size_t k = b; k < e; ++k) {
                const Neighbours& v = band.nb[std::size_t(full[k])];
                for (std::size_t f = 0; f < 6; ++f) {
                    const std::int32_t j = innerOf[std::size_t(v[f])];
                    nb[f][k] = j >= 0 ? j : std::int32_t(k);
                }
            }
        });
    }

    /// Difference of f along axis a at inner voxel i (index units): central, one-sided where
    /// one neighbour is missing, 0 where both are.
    float axisDiff(const float* f, std::size_t i, int a) const {
        const std::int32_t m = nb[std::size_t(2 * a)][i], p = nb[std::size_t(2 * a + 1)][i];
        const float d = f[p] - f[m];
        return (m != std::int32_t(i) && p != std::int32_t(i)) ? d * 0.5f : d;
    }
};

/// A unit normal per inner-band voxel, one array per component (the sweeps below gather
/// six neighbours per voxel; three float arrays keep each gather to one cache line).
struct NormalField {
    std::vector<float> x, y, z;
    void resize(std::size_t n) {
        x.resize(n);
        y.resize(n);
        z.resize(n);
    }
    std::size_t size() const { return x.size(); }
    const std::vector<float>& operator[](int a) const { return a == 0 ? x : a == 1 ? y : z; }
};

/// N0 = grad phi / |grad phi|, and |grad phi| (world units), on the inner band.
void computeNormals(const FlatBand& band, const InnerBand& inner, double dx, bool threaded,
                    NormalField& normals, std::vector<float>& normGrad) {
    normals.resize(inner.size());
    normGrad.resize(inner.size());
    const double invDx = 1.0 / dx;
    forEachBlock(inner.size(), threaded, [&](std::size_t b, std::size_t e) {
        for (std::size_t k = b; k < e; ++k) {
            const openvdb::Vec3d g = band.gradient(inner.full[k]);
            const double len = g.length();
            const bool ok = len > 0.0 && std::isfinite(len);
            const Vec3f n = ok ? Vec3f(g / len) : Vec3f(0.f);
            normals.x[k] = n[0];
            normals.y[k] = n[1];
            normals.z[k] = n[2];
            normGrad[k] = ok ? float(len * invDx) : 0.f;
        }
    });
}

/// One explicit sub-step of dN/dt = div(g grad N) for inner voxels [b, e), renormalising
/// N to unit length: N' = (N + dt F) / |N + dt F| with F = sum over faces of
/// g_f (N_j - N) (iso: g_f = 1, F = sum N_j - 6 N; aniso: g_f = (g_i + g_j) / 2).
/// Scalar reference of diffuseStepAvx2, which computes the same roundings.
void diffuseStep(const InnerBand& inner, const float* g, const NormalField& n, NormalField& out,
                 std::size_t b, std::size_t e) {
    const float *nx = n.x.data(), *ny = n.y.data(), *nz = n.z.data();
    for (std::size_t i = b; i < e; ++i) {
        const float cx = nx[i], cy = ny[i], cz = nz[i];
        float fx = 0.f, fy = 0.f, fz = 0.f;
        if (!g) {
            for (std::size_t f = 0; f < 6; ++f) {
                const std::int32_t j = inner.nb[f][i];
                fx += nx[j];
                fy += ny[j];
                fz += nz[j];
            }
            fx -= 6.f * cx;
            fy -= 6.f * cy;
            fz -= 6.f * cz;
        } else {
            for (std::size_t f = 0; f < 6; ++f) {
                const std::int32_t j = inner.nb[f][i];
                const float gf = 0.5f * (g[i] + g[j]);
                fx += gf * (nx[j] - cx);
                fy += gf * (ny[j] - cy);
                fz += gf * (nz[j] - cz);
            }
        }
        const float x = cx + kNormalDt * fx, y = cy + kNormalDt * fy, z = cz + kNormalDt * fz;
        const float len2 = x * x + y * y + z * z;
        const bool ok = len2 > 0.f;
        const float inv = ok ? 1.f / std::sqrt(len2) : 1.f;
        out.x[i] = ok ? x * inv : cx;
        out.y[i] = ok ? y * inv : cy;
        out.z[i] = ok ? z * inv : cz;
    }
}

#if CURVFLOW_X86
/// diffuseStep on eight voxels at a time (AVX2 gathers). No FMA, so that every rounding is the
/// scalar one and both paths give the same bits (tested).
__attribute__((target("avx2"))) void diffuseStepAvx2(const InnerBand& inner, const float* g,
                                                     const NormalField& n, NormalField& out,
                                                     std::size_t b, std::size_t e) {
    const float *nx = n.x.data(), *ny = n.y.data(), *nz = n.z.data();
    const __m256 dt = _mm256_set1_ps(kNormalDt), six = _mm256_set1_ps(6.f),
                 half = _mm256_set1_ps(0.5f), one = _mm256_set1_ps(1.f),
                 zero = _mm256_setzero_ps();
    std::size_t i = b;
    for (; i + 8 <= e; i += 8) {
        const __m256 cx = _mm256_loadu_ps(nx + i), cy = _mm256_loadu_ps(ny + i),
                     cz = _mm256_loadu_ps(nz + i);
        __m256 fx = zero, fy = zero, fz = zero;
        if (!g) {
            for (std::size_t f = 0; f < 6; ++f) {
                const __m256i j =
                    _mm256_loadu_si256(reinterpret_cast<const __m256i*>(inner.nb[f].data() + i));
                fx = _mm256_add_ps(fx, _mm256_i32gather_ps(nx, j, 4));
                fy = _mm256_add_ps(fy, _mm256_i32gather_ps(ny, j, 4));
                fz = _mm256_add_ps(fz, _mm256_i32gather_ps(nz, j, 4));
            }
            fx = _mm256_sub_ps(fx, _mm256_mul_ps(six, cx));
            fy = _mm256_sub_ps(fy, _mm256_mul_ps(six, cy));
            fz = _mm256_sub_ps(fz, _mm256_mul_ps(six, cz));
        } else {
            const __m256 gi = _mm256_loadu_ps(g + i);
            for (std::size_t f = 0; f < 6; ++f) {
                const __m256i j =
                    _mm256_loadu_si256(reinterpret_cast<const __m256i*>(inner.nb[f].data() + i));
                const __m256 gf = _mm256_mul_ps(half, _mm256_add_ps(gi, _mm256_i32gather_ps(g, j, 4)));
                fx = _mm256_add_ps(fx, _mm256_mul_ps(gf, _mm256_sub_ps(_mm256_i32gather_ps(nx, j, 4), cx)));
                fy = _mm256_add_ps(fy, _mm256_mul_ps(gf, _mm256_sub_ps(_mm256_i32gather_ps(ny, j, 4), cy)));
                fz = _mm256_add_ps(fz, _mm256_mul_ps(gf, _mm256_sub_ps(_mm256_i32gather_ps(nz, j, 4), cz)));
            }
        }
        const __m256 x = _mm256_add_ps(cx, _mm256_mul_ps(dt, fx)),
                     y = _mm256_add_ps(cy, _mm256_mul_ps(dt, fy)),
                     z = _mm256_add_ps(cz, _mm256_mul_ps(dt, fz));
        const __m256 len2 = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(x, x), _mm256_mul_ps(y, y)),
                                          _mm256_mul_ps(z, z));
        const __m256 ok = _mm256_cmp_ps(len2, zero, _CMP_GT_OQ);
        const __m256 inv = _mm256_blendv_ps(one, _mm256_div_ps(one, _mm256_sqrt_ps(len2)), ok);
        _mm256_storeu_ps(out.x.data() + i, _mm256_blendv_ps(cx, _mm256_mul_ps(x, inv), ok));
        _mm256_storeu_ps(out.y.data() + i, _mm256_blendv_ps(cy, _mm256_mul_ps(y, inv), ok));
        _mm256_storeu_ps(out.z.data() + i, _mm256_blendv_ps(cz, _mm256_mul_ps(z, inv), ok));
    }
    diffuseStep(inner, g, n, out, i, e);
}
#endif

/// `iterations` sub-steps of diffuseStep over the inner band. g empty: conductance 1.
/// `next` is scratch. `vectorized`: the AVX2 kernel (same results; only where the CPU has it).
void diffuseNormals(const InnerBand& inner, const std::vector<float>& g, int iterations,
                    bool threaded, bool vectorized, NormalField& normals, NormalField& next) {
    next.resize(normals.size());
    const float* gv = g.empty() ? nullptr : g.data();
    for (int iter = 0; iter < iterations; ++iter) {
        forEachBlock(inner.size(), threaded, [&](std::size_t b, std::size_t e) {
#if CURVFLOW_X86
            if (vectorized) return diffuseStepAvx2(inner, gv, normals, next, b, e);
#endif
            diffuseStep(inner, gv, normals, next, b, e);
        });
        std::swap(normals, next);
    }
}

/// Perona-Malik conductance on the normals' variation per voxel, v^2 = sum_a |dN/da|^2
/// (index units, so v is about the angle the normal turns per voxel): g = exp(-v^2/(2 mu^2)).
void conductance(const InnerBand& inner, const NormalField& normals, double mu, bool threaded,
                 std::vector<float>& g) {
    g.resize(inner.size());
    const float inv2mu2 = float(1.0 / (2.0 * mu * mu));
    forEachBlock(inner.size(), threaded, [&](std::size_t b, std::size_t e) {
        for (std::size_t i = b; i < e; ++i) {
            float v2 = 0.f;
            for (int a = 0; a < 3; ++a) {
                for (int c = 0; c < 3; ++c) {
                    const float d = inner.axisDiff(normals[c].data(), i, a);
                    v2 += d * d;
                }
            }
            g[i] = std::exp(-v2 * inv2mu2);
        }
    });
}

/// div N (1/world units) by central differences.
void divergence(const InnerBand& inner, const NormalField& normals, double dx, bool threaded,
                std::vector<float>& div) {
    div.resize(inner.size());
    const float invDx = float(1.0 / dx);
    forEachBlock(inner.size(), threaded, [&](std::size_t b, std::size_t e) {
        for (std::size_t i = b; i < e; ++i) {
            float d = 0.f;
            for (int a = 0; a < 3; ++a) {
                d += inner.axisDiff(normals[a].data(), i, a);
            }
            div[i] = d * invDx;
        }
    });
}

/// kappa = div(grad phi / |grad phi|) (1/world units) on the inner band by the compact
/// (staggered) scheme: sum over axes of n_a(i + 1/2) - n_a(i - 1/2), with the face normals
/// n_a(i + 1/2) = D+_a phi / |grad phi|_face, where |grad phi|_face combines D+_a phi with the
/// mean of the other central derivatives at the face's two voxels. A face with a missing
/// voxel contributes the central normal of the voxel itself. `grad` is scratch.
///
/// Why: N0 and both divergences of the refit are central differences, which are blind to an
/// odd-even (+-A checkerboard) ripple of phi along an axis. Such a ripple then survives any
/// number of iterations (0.034 voxel at iteration 10 and 0.037 at 40 on the crease scene's
/// faces) and shows as a stripe texture in total curvature. kappa_c - div N0 is ~0 on smooth
/// surfaces and large on the ripple; "aniso" adds it, times its conductance g so that kept
/// creases keep a zero force. Ripple at iteration 40: 0.005 voxel.
void compactCurvature(const FlatBand& band, const InnerBand& inner, double dx, bool threaded,
                      std::vector<openvdb::Vec3d>& grad, std::vector<float>& kappa) {
    grad.resize(band.size());
    forEachBlock(band.size(), threaded, [&](std::size_t b, std::size_t e) {
        for (std::size_t i = b; i < e; ++i) grad[i] = band.gradient(std::int32_t(i));
    });
    kappa.resize(inner.size());
    const double invDx = 1.0 / dx;
    forEachBlock(inner.size(), threaded, [&](std::size_t b, std::size_t e) {
        for (std::size_t k = b; k < e; ++k) {
            const std::int32_t i = inner.full[k];
            const Neighbours& v = band.nb[std::size_t(i)];
            const openvdb::Vec3d& gi = grad[std::size_t(i)];
            const double gl = gi.length();
            double sum = 0.0;
            for (int a = 0; a < 3; ++a) {
                const double central = gl > 0.0 ? gi[a] / gl : 0.0;
                double face[2];
                for (int s = 0; s < 2; ++s) {
                    const std::int32_t j = v[std::size_t(2 * a + s)];
                    if (j == i) {
                        face[s] = central;
                        continue;
                    }
                    const openvdb::Vec3d& gj = grad[std::size_t(j)];
                    const double d = s ? double(band.phi[std::size_t(j)]) - band.phi[std::size_t(i)]
                                       : double(band.phi[std::size_t(i)]) - band.phi[std::size_t(j)];
                    double len2 = d * d;
                    for (int c = 0; c < 3; ++c) {
                        if (c == a) continue;
                        const double t = 0.5 * (gi[c] + gj[c]);
                        len2 += t * t;
                    }
                    face[s] = len2 > 0.0 ? d / std::sqrt(len2) : 0.0;
                }
                sum += face[1] - face[0];
            }
            kappa[k] = float(sum * invDx);
        }
    });
}

class NormalDiffusionFlow final : public Evolver {
public:
    NormalDiffusionFlow(openvdb::FloatGrid::Ptr phi, const EvolverParams& p, bool anisotropic)
        : Evolver(std::move(phi), p), mAnisotropic(anisotropic) {}
    std::string name() const override { return mAnisotropic ? "aniso" : "iso"; }
    /// The refit is second order like mean-curvature flow: dt <= dx^2 / 6.
    double stableDt() const override {
        const double dx = mGrid->voxelSize()[0];
        return dx * dx / 6.0;
    }
    /// Normals on the inner band (|phi| < 3.5 voxels, gradients one-sided at its edge).
    int requiredHalfWidthVoxels() const override { return levelset::requiredHalfWidthVoxels(3); }

protected:
    bool renormalizationDue() const override {
        return mNearEdge || (mIteration + 1) % std::max(1, mParams.renormEvery) == 0;
    }
    void bandRebuilt() override { mBand.nb.clear(); }
    bool renormalizesWhenEnergyRises() const override { return true; }

    bool advance(double dt, double& rms, double& maxChange) override {
        openvdb::FloatGrid& phi = *mGrid;
        const bool threaded = mParams.threaded;
        const double dx = phi.voxelSize()[0];

        // 1. Normals from phi on the inner band.
        if (!mBand.matches(phi)) mBand.build(phi, threaded);
        mBand.load(threaded);
        mInner.select(mBand, kInnerBand * float(dx), threaded);
        computeNormals(mBand, mInner, dx, threaded, mN0, mNormGrad);
        mNormals = mN0;

        // 2. Process the normals (anisotropic: conductance from a regularised copy).
        mG.clear();
        if (mAnisotropic) {
            mRegularised = mN0;
            diffuseNormals(mInner, {}, mParams.regularizationIterations, threaded, mVectorized,
                           mRegularised, mScratch);
            conductance(mInner, mRegularised, mParams.conductance, threaded, mG);
        }
        diffuseNormals(mInner, mG, mParams.normalIterations, threaded, mVectorized, mNormals,
                       mScratch);

        // 3. Refit phi: dphi/dt = |grad phi| (div N0 - div N); outer band left to the tracker.
        divergence(mInner, mNormals, dx, threaded, mDivTarget);
        mIncrement.resize(mInner.size());
        double sumSq = 0.0;
        maxChange = 0.0;
        bool finite = true;
        for (int r = 0; r < mParams.refitIterations && finite; ++r) {
            if (r > 0) computeNormals(mBand, mInner, dx, threaded, mN0, mNormGrad);
            divergence(mInner, mN0, dx, threaded, mDivNow);
            if (mAnisotropic) compactCurvature(mBand, mInner, dx, threaded, mGrad, mKappaC);
            forEachBlock(mInner.size(), threaded, [&](std::size_t b, std::size_t e) {
                for (std::size_t i = b; i < e; ++i) {
                    double force = double(mDivNow[i]) - double(mDivTarget[i]);
                    if (mAnisotropic) {  // odd-even damping, near the interface, edge-stopped
                        const float p = mBand.phi[std::size_t(mInner.full[i])];
                        if (std::abs(p) < kRippleBand * dx) {
                            force += double(mG[i]) * (double(mKappaC[i]) - double(mDivNow[i]));
                        }
                    }
                    mIncrement[i] = float(dt * double(mNormGrad[i]) * force);
                }
            });
            // Apply (serially: cheap, and the sums are then in a fixed order).
            ChangeSums c;
            for (std::size_t k = 0; k < mInner.size(); ++k) {
                const std::size_t i = std::size_t(mInner.full[k]);
                const float p = mBand.phi[i];
                const float q = p + mIncrement[k];
                mBand.phi[i] = q;
                *mBand.value[i] = q;
                if (!std::isfinite(q)) { c.finite = false; continue; }
                if (std::abs(p) < dx) {
                    const double dv = mIncrement[k] / dx;
                    c.sumSq += dv * dv;
                    c.maxAbs = std::max(c.maxAbs, std::abs(dv));
                    ++c.count;
                }
            }
            sumSq += c.rms() * c.rms();
            maxChange = std::max(maxChange, c.maxAbs);
            finite = c.finite;
        }
        rms = std::sqrt(sumSq);

        // 4. Has the interface come near the band's edge? (Then rebuild it now.)
        const float edgeLimit = (float(mHalfWidth) - kEdgeMargin) * float(dx);
        mNearEdge = false;
        for (const std::int32_t i : mBand.edge) {
            if (std::abs(mBand.phi[std::size_t(i)]) < edgeLimit) {
                mNearEdge = true;
                break;
            }
        }
        return finite;
    }

private:
    bool mAnisotropic;
    bool mNearEdge = false;
    bool mVectorized = mParams.vectorized && cpuHasAvx2Fma();
    FlatBand mBand;
    InnerBand mInner;
    NormalField mN0, mNormals, mRegularised, mScratch;
    std::vector<float> mNormGrad, mDivTarget, mDivNow, mG, mIncrement;
    std::vector<openvdb::Vec3d> mGrad;
    std::vector<float> mKappaC;
};
}  // namespace

std::unique_ptr<Evolver> makeNormalDiffusionFlow(openvdb::FloatGrid::Ptr phi,
                                                 const EvolverParams& params, bool anisotropic) {
    return std::make_unique<NormalDiffusionFlow>(std::move(phi), params, anisotropic);
}

}  // namespace curvflow::levelset::detail
