// SPDX-License-Identifier: Apache-2.0
/// @file render/render.cc
/// @brief Tiles on TBB, active spans by hierarchical DDA over the dilated topology, the surface
/// and volume marchers, shading, AOVs and the pixel trace.
#include "render/render.h"

#include <openvdb/math/DDA.h>
#include <openvdb/math/Ray.h>
#include <openvdb/tools/Morphology.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <memory>
#include <sstream>

#include "curvature/util/error.h"
#include "curvature/util/timer.h"

namespace curvflow::render {

using curvature::Measure;
using curvature::MeasureSet;
using curvature::MeasureValues;
using curvature::Need;

Mode parseMode(std::string_view s) {
    if (s == "surface") return Mode::Surface;
    if (s == "volume") return Mode::Volume;
    throw ConfigError(detail::concat("unknown render mode '", s, "' (known: surface, volume)"));
}
std::string_view name(Mode m) { return m == Mode::Surface ? "surface" : "volume"; }

Shading parseShading(std::string_view s) {
    if (s == "none") return Shading::None;
    if (s == "gooch") return Shading::Gooch;
    if (s == "phong") return Shading::Phong;
    throw ConfigError(detail::concat("unknown shading '", s, "' (known: none, gooch, phong)"));
}
std::string_view name(Shading s) {
    return s == Shading::None ? "none" : (s == Shading::Gooch ? "gooch" : "phong");
}

std::vector<std::string> aovChannelNames(const std::vector<std::string>& aovs) {
    std::vector<std::string> out;
    for (const std::string& a : aovs) {
        if (a == "depth") {
            out.push_back("depth");
            continue;
        }
        const Measure m = curvature::parseMeasure(a);
        for (const std::string& c : curvature::columnNames(m)) out.push_back(c);
    }
    return out;
}

namespace {

using BoolTree = openvdb::BoolTree;
using VdbRay = openvdb::math::Ray<double>;
using Hdda = openvdb::math::VolumeHDDA<BoolTree, VdbRay, BoolTree::RootNodeType::ChildNodeType::LEVEL>;

/// One AOV channel: where its value comes from.
struct AovSlot {
    int channel = 0;
    bool depth = false;
    int component = 0;  ///< offset into MeasureValues::v
};

/// Everything derived from the settings once per render (STYLE 4.1: configure, validate, run).
struct Setup {
    const openvdb::FloatGrid* grid = nullptr;
    RenderSettings s;
    MeasureSet shadeSet;       ///< what shading, colour, opacity and AOVs need
    MeasureSet opacitySet;     ///< what opacity alone needs (volume mode pre-test)
    Need shadeNeed = Need::Gradient, opacityNeed = Need::Value;
    std::vector<std::string> channels;
    std::vector<AovSlot> aovs;
    double voxelWorld = 1.0, stepWorld = 0.5, refineWorld = 1e-3;
    BoolTree::Ptr mask;                ///< dilated topology (skipEmpty)
    openvdb::CoordBBox bbox;           ///< index bbox [min, max + 1] of the dilated topology
    Eigen::Vector3d lightCamera;
    int probeRadius = 2;
    double distanceFactor = 0.0;  ///< > 0: sphere tracing, lattice steps per world unit of |f|
    bool skipCells = false;       ///< volume: skipTransparentCells applies (opacity over Value)
    bool inactiveSigns = false;   ///< surface: skipInactiveCells applies
    /// the grid's leaves for every tile's probe (built once; empty for sparse boxes)
    std::shared_ptr<const curvature::LeafTable> leaves;
};

Setup makeSetup(const openvdb::FloatGrid& grid, const RenderSettings& settings) {
    Setup u;
    u.grid = &grid;
    u.s = settings;
    u.leaves = std::make_shared<const curvature::LeafTable>(grid);
    const RenderSettings& s = u.s;
    CF_CHECK(ConfigError, std::isfinite(s.stepVoxels) && s.stepVoxels > 0.0,
             "render step must be positive (voxels), got ", s.stepVoxels);
    CF_CHECK(ConfigError, s.refineVoxels > 0.0 && s.refineVoxels <= s.stepVoxels,
             "surface refinement tolerance must be in (0, step], got ", s.refineVoxels);
    CF_CHECK(ConfigError, s.refStepVoxels > 0.0, "reference step must be positive, got ",
             s.refStepVoxels);
    CF_CHECK(ConfigError, s.opacityCutoff > 0.0 && s.opacityCutoff <= 1.0,
             "opacity cutoff must be in (0, 1], got ", s.opacityCutoff);
    CF_CHECK(ConfigError, s.tileSize >= 1, "tile size must be >= 1, got ", s.tileSize);
    CF_CHECK(ConfigError, std::isfinite(s.iso), "isovalue must be finite");
    CF_CHECK(ConfigError, s.lightCamera.norm() > 0.0, "light direction must be non-zero");
    CF_CHECK(ConfigError, !grid.tree().empty() || grid.tree().activeVoxelCount() > 0,
             "grid '", grid.getName(), "' has no active voxels: nothing to render");
    const openvdb::Vec3d vs = grid.voxelSize();
    u.voxelWorld = std::min({vs[0], vs[1], vs[2]});
    u.stepWorld = s.stepVoxels * u.voxelWorld;
    u.refineWorld = s.refineVoxels * u.voxelWorld;
    u.lightCamera = s.lightCamera.normalized();
    if (s.mode == Mode::Surface && s.distanceStepping &&
        grid.getGridClass() == openvdb::GRID_LEVEL_SET) {
        u.distanceFactor = 0.8 / u.stepWorld;  // |grad f| = 1: |f| is a safe distance
    }

    // Volume mode without an opacity stage: a Levoy ramp at the isovalue, 1 voxel wide.
    if (s.mode == Mode::Volume && !s.transfer.hasOpacity()) {
        Stage o;
        o.kind = Stage::Kind::LevoyOpacity;
        o.iso = s.iso;
        u.s.transfer.addOpacity(o);
    }
    u.s.transfer.prepare(u.voxelWorld, u.stepWorld, s.refStepVoxels * u.voxelWorld);

    u.shadeSet = u.s.transfer.measures();
    u.shadeSet.add(Measure::Value);  // traces and AOVs report it; free from the probe
    if (s.shading != Shading::None) u.shadeSet.add(Measure::Normal);
    for (const Stage& st : u.s.transfer.opacityStages()) {
        if (st.kind == Stage::Kind::LevoyOpacity) u.opacitySet.add(Measure::Value).add(Measure::GradMag);
        for (int i = 0; i < st.table.dimension(); ++i) u.opacitySet.add(st.table.axis(i).measure);
    }
    u.channels = {"R", "G", "B", "A"};
    for (const std::string& a : s.aovs) {
        if (a == "depth") {
            AovSlot slot;
            slot.channel = static_cast<int>(u.channels.size());
            slot.depth = true;
            u.aovs.push_back(slot);
            u.channels.push_back("depth");
            continue;
        }
        const Measure m = curvature::parseMeasure(a);
        u.shadeSet.add(m);
        const std::vector<std::string> cols = curvature::columnNames(m);
        for (int c = 0; c < static_cast<int>(cols.size()); ++c) {
            AovSlot slot;
            slot.channel = static_cast<int>(u.channels.size());
            slot.component = curvature::componentOffset(m) + c;
            u.aovs.push_back(slot);
            u.channels.push_back(cols[c]);
        }
    }
    u.shadeNeed = std::max(u.shadeSet.maxNeed(), Need::Gradient);
    u.opacityNeed = u.opacitySet.maxNeed();

    curvature::Probe probe(grid, s.filters);  // validates the filter set against the grid
    u.probeRadius = probe.radius();
    const bool bounded =
        probe.visit([](auto& p) { return p.valueAbsWeightSum() > 0.0; });
    if (s.mode == Mode::Volume && s.skipTransparentCells && bounded) {
        // only an opacity table over Value can make a whole cell transparent
        for (const Stage& st : u.s.transfer.opacityStages()) {
            if (st.kind != Stage::Kind::OpacityTable) continue;
            for (int i = 0; i < st.table.dimension(); ++i) {
                u.skipCells |= st.table.axis(i).measure == Measure::Value;
            }
        }
    }

    // Surface mode on a level set: where the mask (the topology dilated by r as a box) is off
    // at cell i0, the footprint [i0 - r + 1, i0 + r] holds only inactive voxels, all of one
    // sign in a proper band (voxels of both signs would have the surface, and so active
    // voxels, between them), so f - iso has the sign of (that voxel - iso). Needs: no active
    // tiles (the dilation ignores them), a partition-of-unity value kernel (a constant
    // footprint gives that constant), an isovalue well inside the background.
    const double bg = std::abs(static_cast<double>(grid.background()));
    u.inactiveSigns = s.mode == Mode::Surface && s.skipInactiveCells && bounded &&
                      grid.getGridClass() == openvdb::GRID_LEVEL_SET &&
                      grid.tree().activeTileCount() == 0 && std::abs(s.iso) < 0.5 * bg;

    u.mask = BoolTree::Ptr(new BoolTree(grid.tree(), false, openvdb::TopologyCopy()));
    if (s.mode == Mode::Volume) {
        // A volume-mode sample whose footprint leaves the active voxels is transparent, so only
        // samples in active cells matter (the cell is part of its own footprint): the active
        // topology itself, and within its bounding box [m, M] only x in [m + r - 1, M - r + 1]
        // (cell i0 has footprint [i0 - r + 1, i0 + r]). Skipping the rest changes no pixel.
        openvdb::CoordBBox active;
        grid.tree().evalActiveVoxelBoundingBox(active);
        u.bbox = openvdb::CoordBBox(active.min().offsetBy(u.probeRadius - 1),
                                    active.max().offsetBy(1 - u.probeRadius));
    } else {
        // Surface mode: the active topology dilated by the probe radius as a box (every voxel
        // a sample's footprint can touch): samples outside it see only inactive (background)
        // voxels, which hold no crossing in a level set's band.
        if (u.probeRadius > 0) {
            openvdb::tools::dilateActiveValues(*u.mask, u.probeRadius,
                                               openvdb::tools::NN_FACE_EDGE_VERTEX,
                                               openvdb::tools::IGNORE_TILES);
        }
        u.mask->root().evalActiveBoundingBox(u.bbox, /*visitVoxels=*/false);
        u.bbox.max().offset(1);  // node bboxes become [origin, origin + dim]
    }
    return u;
}

/// Per-ray counters, summed per tile in pixel order (deterministic).
struct Counters {
    std::uint64_t rays = 0, hits = 0, samples = 0, refine = 0, shade = 0, early = 0, outside = 0;
    std::uint64_t transparent = 0, inactive = 0;
    double marched = 0.0, skipped = 0.0;
    void add(const Counters& o) {
        rays += o.rays; hits += o.hits; samples += o.samples; refine += o.refine;
        shade += o.shade; early += o.early; outside += o.outside; transparent += o.transparent;
        inactive += o.inactive;
        marched += o.marched; skipped += o.skipped;
    }
};

/// Spans of one ray in world t (the index ray keeps the world parameter: its direction is
/// J dir, not normalised).
class SpanFinder {
public:
    explicit SpanFinder(const Setup& u) : mU(u), mAcc(*u.mask) {}
    /// @return false when the ray misses the bounding box. totalLength: the clipped length.
    bool find(const Ray& rayWorld, std::vector<Span>& spans, double& clippedLength) {
        spans.clear();
        const openvdb::math::Transform& xf = mU.grid->transform();
        const openvdb::Vec3d o(rayWorld.origin.x(), rayWorld.origin.y(), rayWorld.origin.z());
        const openvdb::Vec3d d(rayWorld.dir.x(), rayWorld.dir.y(), rayWorld.dir.z());
        const openvdb::Vec3d oi = xf.worldToIndex(o);
        const openvdb::Vec3d di = xf.worldToIndex(o + d) - oi;
        VdbRay ray(oi, di, std::max(rayWorld.tMin, 0.0), rayWorld.tMax);
        if (!ray.clip(mU.bbox)) return false;
        clippedLength = ray.t1() - ray.t0();
        if (!mU.s.skipEmpty) {
            spans.push_back({ray.t0(), ray.t1()});
            return true;
        }
        mTimes.clear();
        mHdda.hits(ray, mAcc, mTimes);
        for (const auto& t : mTimes) {
            if (t.t1 > t.t0) spans.push_back({t.t0, t.t1});
        }
        return true;
    }

private:
    const Setup& mU;
    openvdb::tree::ValueAccessor<const BoolTree, false> mAcc;
    Hdda mHdda;
    std::vector<VdbRay::TimeSpan> mTimes;
};

/// Shading g(n.l) applied to a base colour (n outward; l, v towards light and eye, unit).
Eigen::Vector3d shade(Shading shading, const Eigen::Vector3d& c, Eigen::Vector3d n,
                      const Eigen::Vector3d& l, const Eigen::Vector3d& v) {
    if (shading == Shading::None || n.squaredNorm() == 0.0) return c;
    if (n.dot(v) < 0.0) n = -n;  // two-sided: light the side facing the eye
    const double ndotl = n.dot(l);
    if (shading == Shading::Gooch) {
        // Gooch et al. 1998: a cool-to-warm tone in (1 + n.l)/2, multiplied with the colour.
        const Eigen::Vector3d cool(0.40, 0.44, 0.64), warm(1.0, 0.97, 0.86);
        const double t = 0.5 * (1.0 + ndotl);
        return c.cwiseProduct(cool + t * (warm - cool));
    }
    // Blinn-Phong.
    const Eigen::Vector3d h = (l + v).normalized();
    const double spec = std::pow(std::max(0.0, n.dot(h)), 40.0);
    return c * (0.22 + 0.78 * std::max(0.0, ndotl)) + Eigen::Vector3d::Constant(0.25 * spec);
}

template <class ProbeType>
class Marcher {
public:
    Marcher(const Setup& u, ProbeType& probe, std::vector<TraceSample>* trace)
        : mU(u), mProbe(probe), mSpans(u), mTrace(trace), mMaskAcc(*u.mask),
          mGridAcc(u.grid->getConstAccessor()) {
        mLightWorld = u.s.camera.worldFromCamera().linear() * u.lightCamera;
        mAov.resize(u.aovs.size());
    }

    /// Render one pixel into `px` (channels of the Setup, zeroed by the caller).
    void pixel(int x, int y, float* px, Counters& c) {
        Ray ray = mU.s.camera.pixelRay(x, y);
        double clipped = 0.0;
        if (!mSpans.find(ray, mSpanList, clipped)) return;
        ++c.rays;
        double marched = 0.0;
        for (const Span& sp : mSpanList) marched += sp.length();
        c.marched += marched;
        c.skipped += std::max(0.0, clipped - marched);
        if (mTrace) {
            for (const Span& sp : mSpanList) {
                TraceSample t;
                t.kind = TraceSample::Kind::Span;
                t.t = sp.t0;
                t.t1 = sp.t1;
                t.xWorld = ray.at(sp.t0);
                mTrace->push_back(t);
            }
        }
        if (mU.s.mode == Mode::Surface) {
            surface(ray, px, c);
        } else {
            volume(ray, px, c);
        }
    }

private:
    double valueAt(const Ray& ray, double t, std::uint32_t* flags = nullptr) {
        const curvature::Sample s = mProbe.atWorld(ray.at(t), Need::Value);
        if (flags) *flags = s.flags;
        return s.value - mU.s.iso;
    }

    void traceMarch(const Ray& ray, double t, double f, std::uint32_t flags,
                    TraceSample::Kind kind) {
        TraceSample ts;
        ts.kind = kind;
        ts.t = t;
        ts.xWorld = ray.at(t);
        ts.value = f + mU.s.iso;
        ts.flags = flags;
        mTrace->push_back(ts);
    }

    void traceShade(const Ray& ray, double t, const MeasureValues& mv, const Eigen::Vector4d& rgba,
                    double accumulated, TraceSample::Kind kind) {
        TraceSample ts;
        ts.kind = kind;
        ts.t = t;
        ts.xWorld = ray.at(t);
        ts.value = mv[Measure::Value];
        ts.flags = mv.flags;
        ts.rgba = rgba;
        ts.accumulatedAlpha = accumulated;
        for (int i = 0; i < curvature::kMeasureCount; ++i) {
            const Measure m = static_cast<Measure>(i);
            if (!mU.shadeSet.contains(m)) continue;
            const std::vector<std::string> cols = curvature::columnNames(m);
            for (std::size_t k = 0; k < cols.size(); ++k) {
                ts.measures.emplace_back(cols[k], mv.components(m)[k]);
            }
        }
        mTrace->push_back(ts);
    }

    /// Measures and shaded colour at t (one full probe).
    MeasureValues measure(const Ray& ray, double t, Counters& c) {
        const curvature::Sample s = mProbe.atWorld(ray.at(t), mU.shadeNeed);
        ++c.shade;
        if (s.flags & curvature::kOutsideBand) ++c.outside;
        curvature::EvaluateOptions eo;
        eo.gradientThreshold = mU.s.gradientThreshold;
        return curvature::evaluate(s, mU.shadeSet, mU.s.inside, -ray.dir, eo);
    }

    Eigen::Vector3d shadedColor(const MeasureValues& mv, const Ray& ray) const {
        const Eigen::Vector3d base = mU.s.transfer.color(mv);
        return shade(mU.s.shading, base, mv.vec(Measure::Normal), mLightWorld, -ray.dir);
    }

    /// f - iso at t when cell floor(x) has an all-inactive footprint (Setup::inactiveSigns):
    /// the inactive value there, without a probe. False: probe it.
    bool inactiveValue(const Ray& ray, double t, double& f) {
        const Eigen::Vector3d xi = mProbe.indexFromWorld(ray.at(t));
        const openvdb::Coord ijk(static_cast<int>(std::floor(xi[0])),
                                 static_cast<int>(std::floor(xi[1])),
                                 static_cast<int>(std::floor(xi[2])));
        if (mMaskAcc.isValueOn(ijk)) return false;
        f = static_cast<double>(mGridAcc.getValue(ijk)) - mU.s.iso;
        return true;
    }

    /// Surface mode: the first sign change of f - iso on the lattice, refined, shaded once.
    void surface(const Ray& ray, float* px, Counters& c) {
        const double h = mU.stepWorld;
        bool havePrev = false, prevProbed = true;
        double tPrev = 0.0, fPrev = 0.0;
        for (const Span& sp : mSpanList) {
            const double k0 = std::ceil(sp.t0 / h), k1 = std::floor(sp.t1 / h);
            for (double k = k0; k <= k1;) {
                const double t = k * h;
                std::uint32_t flags = 0;
                double f = 0.0;
                bool probed = true;
                if (mU.inactiveSigns && inactiveValue(ray, t, f)) {
                    probed = false;
                    flags = curvature::kOutsideBand;
                    ++c.inactive;
                } else {
                    f = valueAt(ray, t, mTrace ? &flags : nullptr);
                }
                ++c.samples;
                if (mTrace) traceMarch(ray, t, f, flags, TraceSample::Kind::March);
                if (havePrev && ((fPrev > 0.0) != (f > 0.0))) {
                    // The bracket's ends must be probed values: probe the one that was not.
                    if (!prevProbed) fPrev = valueAt(ray, tPrev);
                    if (!probed) f = valueAt(ray, t);
                    if ((fPrev > 0.0) != (f > 0.0)) {
                        hit(ray, refine(ray, tPrev, fPrev, t, f, c), px, c);
                        return;
                    }
                    probed = true;  // no crossing after all (a band thinner than assumed)
                }
                havePrev = true;
                prevProbed = probed;
                tPrev = t;
                fPrev = f;
                // Sphere tracing on the lattice: |f| is a lower bound on the distance to the
                // surface for a distance field, so whole steps below 0.8 |f| cannot skip it.
                k += std::max(1.0, std::floor(mU.distanceFactor * std::abs(f)));
            }
        }
    }

    /// Bracketed root of f on [a, b] (f(a), f(b) of opposite sides of 0) to refineWorld:
    /// Illinois false position, falling back to bisection when it stalls.
    double refine(const Ray& ray, double a, double fa, double b, double fb, Counters& c) {
        int side = 0;
        for (int it = 0; it < 100 && (b - a) > mU.refineWorld; ++it) {
            double t = (a * fb - b * fa) / (fb - fa);
            if (!(t > a && t < b) || it % 4 == 3) t = 0.5 * (a + b);  // safeguard
            const double ft = valueAt(ray, t);
            ++c.refine;
            if (mTrace) traceMarch(ray, t, ft, 0, TraceSample::Kind::Refine);
            if (ft == 0.0) return t;
            if ((ft > 0.0) == (fb > 0.0)) {
                b = t;
                fb = ft;
                if (side == -1) fa *= 0.5;
                side = -1;
            } else {
                a = t;
                fa = ft;
                if (side == +1) fb *= 0.5;
                side = +1;
            }
        }
        const double t = (a * fb - b * fa) / (fb - fa);
        return (t >= a && t <= b) ? t : 0.5 * (a + b);
    }

    void hit(const Ray& ray, double t, float* px, Counters& c) {
        ++c.hits;
        const MeasureValues mv = measure(ray, t, c);
        const Eigen::Vector3d rgb = shadedColor(mv, ray);
        px[0] = static_cast<float>(rgb[0]);
        px[1] = static_cast<float>(rgb[1]);
        px[2] = static_cast<float>(rgb[2]);
        px[3] = 1.0f;
        for (std::size_t i = 0; i < mU.aovs.size(); ++i) {
            const AovSlot& a = mU.aovs[i];
            px[a.channel] = static_cast<float>(a.depth ? t : mv.v[a.component]);
        }
        if (mTrace) traceShade(ray, t, mv, Eigen::Vector4d(rgb[0], rgb[1], rgb[2], 1.0), 1.0,
                               TraceSample::Kind::Hit);
    }

    /// Volume mode: front-to-back compositing of post-classified samples (Sec. 5).
    void volume(const Ray& ray, float* px, Counters& c) {
        const double h = mU.stepWorld;
        Eigen::Vector3d color = Eigen::Vector3d::Zero();
        double alpha = 0.0;
        std::fill(mAov.begin(), mAov.end(), 0.0);
        const bool preTest = mU.opacityNeed < mU.shadeNeed;
        curvature::EvaluateOptions eo;
        eo.gradientThreshold = mU.s.gradientThreshold;
        bool done = false;
        for (const Span& sp : mSpanList) {
            const double k0 = std::ceil(sp.t0 / h), k1 = std::floor(sp.t1 / h);
            for (double k = k0; k <= k1 && !done; k += 1.0) {
                const double t = k * h;
                ++c.samples;
                if (mU.skipCells && !mTrace) {
                    // Whole cells whose value bound lies where the opacity is 0: no probe.
                    double lo = 0.0, hi = 0.0;
                    std::uint32_t flags = 0;
                    if (mProbe.cellValueBounds(mProbe.indexFromWorld(ray.at(t)), lo, hi, flags)) {
                        if (flags & curvature::kOutsideBand) {
                            ++c.outside;
                            continue;
                        }
                        if (mU.s.transfer.opacityZeroOverValues(lo, hi)) {
                            ++c.transparent;
                            continue;
                        }
                    }
                }
                if (preTest) {
                    // Opacity first, from the cheaper derivatives it needs; most samples stop here.
                    const curvature::Sample s0 = mProbe.atWorld(ray.at(t), mU.opacityNeed);
                    // A footprint that leaves the active voxels sees background values, not
                    // data (the faces of a dense volume): transparent, as in Teem's gage.
                    if (s0.flags & curvature::kOutsideBand) {
                        ++c.outside;
                        continue;
                    }
                    const MeasureValues m0 =
                        curvature::evaluate(s0, mU.opacitySet, mU.s.inside, -ray.dir, eo);
                    if (mU.s.transfer.correctedOpacity(m0) <= 0.0) {
                        if (mTrace) traceMarch(ray, t, s0.value - mU.s.iso, s0.flags,
                                               TraceSample::Kind::March);
                        continue;
                    }
                }
                const MeasureValues mv = measure(ray, t, c);
                const double a = (mv.flags & curvature::kOutsideBand)
                                     ? 0.0
                                     : mU.s.transfer.correctedOpacity(mv);
                if (a <= 0.0) {
                    if (mTrace) traceMarch(ray, t, mv[Measure::Value] - mU.s.iso, mv.flags,
                                           TraceSample::Kind::March);
                    continue;
                }
                const Eigen::Vector3d rgb = shadedColor(mv, ray);
                const double w = (1.0 - alpha) * a;
                color += w * rgb;
                alpha += w;
                for (std::size_t i = 0; i < mU.aovs.size(); ++i) {
                    const AovSlot& s = mU.aovs[i];
                    mAov[i] += w * (s.depth ? t : mv.v[s.component]);
                }
                if (mTrace) traceShade(ray, t, mv, Eigen::Vector4d(rgb[0], rgb[1], rgb[2], a),
                                       alpha, TraceSample::Kind::Composite);
                if (alpha >= mU.s.opacityCutoff) {
                    ++c.early;  // early ray termination
                    done = true;
                }
            }
            if (done) break;
        }
        if (alpha <= 0.0) return;
        ++c.hits;
        for (int k = 0; k < 3; ++k) px[k] = static_cast<float>(color[k]);
        px[3] = static_cast<float>(alpha);
        for (std::size_t i = 0; i < mU.aovs.size(); ++i) {
            px[mU.aovs[i].channel] = static_cast<float>(mAov[i] / alpha);
        }
    }

    const Setup& mU;
    ProbeType& mProbe;
    SpanFinder mSpans;
    std::vector<Span> mSpanList;
    std::vector<TraceSample>* mTrace;
    openvdb::tree::ValueAccessor<const BoolTree, false> mMaskAcc;
    openvdb::FloatGrid::ConstAccessor mGridAcc;
    Eigen::Vector3d mLightWorld;
    std::vector<double> mAov;
};

/// Render the pixels of one tile (x0..x1, y0..y1) into `image`.
void renderTile(const Setup& u, int x0, int y0, int x1, int y1, Image& image, Counters& c) {
    curvature::Probe probe(*u.grid, u.s.filters);
    probe.setLeafTable(u.leaves.get());
    probe.visit([&](auto& p) {
        p.setGradientThreshold(u.s.gradientThreshold);
        Marcher<std::decay_t<decltype(p)>> marcher(u, p, nullptr);
        std::vector<float> px(u.channels.size());
        for (int y = y0; y < y1; ++y) {
            for (int x = x0; x < x1; ++x) {
                std::fill(px.begin(), px.end(), 0.0f);
                marcher.pixel(x, y, px.data(), c);
                for (std::size_t k = 0; k < px.size(); ++k) image.at(int(k), x, y) = px[k];
            }
        }
    });
}

}  // namespace

Image render(const openvdb::FloatGrid& grid, const RenderSettings& settings, RenderStats* stats,
             Progress* progress) {
    WallTimer timer;
    const Setup u = makeSetup(grid, settings);
    const Camera& cam = u.s.camera;
    Image image(cam.width(), cam.height(), u.channels);
    const int ts = u.s.tileSize;
    const int nx = (cam.width() + ts - 1) / ts, ny = (cam.height() + ts - 1) / ts;
    const int nTiles = nx * ny;
    std::vector<Counters> counters(nTiles);
    if (progress) progress->begin("render", nTiles);
    const int threads = u.s.threads > 0 ? u.s.threads : tbb::this_task_arena::max_concurrency();
    auto body = [&](int tile) {
        if (progress && progress->cancelled()) return;
        const int tx = tile % nx, ty = tile / nx;
        renderTile(u, tx * ts, ty * ts, std::min(cam.width(), (tx + 1) * ts),
                   std::min(cam.height(), (ty + 1) * ts), image, counters[tile]);
        if (progress) progress->advance(1);
    };
    if (threads <= 1) {
        for (int tile = 0; tile < nTiles; ++tile) body(tile);
    } else {
        tbb::task_arena arena(threads);
        arena.execute([&] {
            tbb::parallel_for(tbb::blocked_range<int>(0, nTiles, 1),
                              [&](const tbb::blocked_range<int>& r) {
                                  for (int tile = r.begin(); tile != r.end(); ++tile) body(tile);
                              });
        });
    }
    if (progress) progress->end();
    if (stats) {
        Counters total;
        for (const Counters& c : counters) total.add(c);  // tile order: deterministic sums
        *stats = RenderStats{};
        stats->rays = total.rays;
        stats->hits = total.hits;
        stats->samples = total.samples;
        stats->refineProbes = total.refine;
        stats->shadeProbes = total.shade;
        stats->earlyTerminations = total.early;
        stats->outsideBand = total.outside;
        stats->transparentCells = total.transparent;
        stats->inactiveCells = total.inactive;
        stats->lengthMarchedWorld = total.marched;
        stats->lengthSkippedWorld = total.skipped;
        stats->threads = threads;
        stats->seconds = timer.seconds();
    }
    return image;
}

std::vector<TraceSample> tracePixel(const openvdb::FloatGrid& grid, const RenderSettings& settings,
                                    int x, int y, std::vector<float>* pixel) {
    CF_CHECK(ConfigError, x >= 0 && y >= 0 && x < settings.camera.width() &&
                              y < settings.camera.height(),
             "pixel (", x, ", ", y, ") is outside the ", settings.camera.width(), "x",
             settings.camera.height(), " image");
    const Setup u = makeSetup(grid, settings);
    std::vector<TraceSample> trace;
    std::vector<float> px(u.channels.size(), 0.0f);
    Counters c;
    curvature::Probe probe(grid, u.s.filters);
    probe.setLeafTable(u.leaves.get());
    probe.visit([&](auto& p) {
        p.setGradientThreshold(u.s.gradientThreshold);
        Marcher<std::decay_t<decltype(p)>> marcher(u, p, &trace);
        marcher.pixel(x, y, px.data(), c);
    });
    if (pixel) *pixel = px;
    return trace;
}

std::string formatTrace(const std::vector<TraceSample>& trace) {
    std::ostringstream os;
    os << std::setprecision(9);
    for (const TraceSample& s : trace) {
        switch (s.kind) {
            case TraceSample::Kind::Span:
                os << "span    t=[" << s.t << ", " << s.t1 << "]\n";
                continue;
            case TraceSample::Kind::March: os << "sample "; break;
            case TraceSample::Kind::Refine: os << "refine "; break;
            case TraceSample::Kind::Hit: os << "hit    "; break;
            case TraceSample::Kind::Composite: os << "compose"; break;
        }
        os << " t=" << s.t << " x=(" << s.xWorld.x() << "," << s.xWorld.y() << ","
           << s.xWorld.z() << ") value=" << s.value << " flags=" << s.flags;
        if (s.kind == TraceSample::Kind::Hit || s.kind == TraceSample::Kind::Composite) {
            os << " rgba=(" << s.rgba[0] << "," << s.rgba[1] << "," << s.rgba[2] << ","
               << s.rgba[3] << ") accumulated-alpha=" << s.accumulatedAlpha;
            for (const auto& [n, v] : s.measures) os << " " << n << "=" << v;
        }
        os << "\n";
    }
    return os.str();
}

std::pair<double, double> visibleRange(const openvdb::FloatGrid& grid,
                                       const RenderSettings& settings, Measure m,
                                       int previewPixels) {
    CF_CHECK(ConfigError, curvature::componentCount(m) == 1, "visibleRange: '", curvature::name(m),
             "' is not a scalar measure");
    RenderSettings s = settings;
    const double scale =
        double(previewPixels) / std::max(settings.camera.width(), settings.camera.height());
    s.camera = settings.camera.resized(
        {std::max(1, int(std::lround(settings.camera.width() * scale))),
         std::max(1, int(std::lround(settings.camera.height() * scale)))});
    s.aovs = {std::string(curvature::name(m))};
    s.shading = Shading::None;
    TransferFunction opacityOnly;
    for (const Stage& o : settings.transfer.opacityStages()) opacityOnly.addOpacity(o);
    s.transfer = opacityOnly;
    const Image img = render(grid, s);
    const std::vector<float>& a = img.channel("A");
    const std::vector<float>& v = img.channel(4);
    std::vector<double> values;
    for (std::size_t i = 0; i < a.size(); ++i) {
        if (a[i] > 0.5f) values.push_back(v[i]);
    }
    if (values.empty()) return {0.0, 0.0};
    std::sort(values.begin(), values.end());
    auto pct = [&](double p) { return values[std::size_t(p * (values.size() - 1) + 0.5)]; };
    return {pct(0.02), pct(0.98)};
}

ImageMetadata renderMetadata(const openvdb::FloatGrid& grid, const RenderSettings& s,
                             const RenderStats* stats) {
    ImageMetadata m;
    auto num = [](double v) {
        std::ostringstream os;
        os << std::setprecision(17) << v;
        return os.str();
    };
    m["curvflow.camera"] = s.camera.describe();
    m["curvflow.mode"] = std::string(name(s.mode));
    m["curvflow.iso"] = num(s.iso);
    m["curvflow.filters"] = s.filters.spec();
    m["curvflow.inside"] = std::string(curvature::name(s.inside));
    m["curvflow.shading"] = std::string(name(s.shading));
    m["curvflow.transfer"] = s.transfer.toJson();
    m["curvflow.stepVoxels"] = num(s.stepVoxels);
    m["curvflow.refineVoxels"] = num(s.refineVoxels);
    m["curvflow.refStepVoxels"] = num(s.refStepVoxels);
    m["curvflow.opacityCutoff"] = num(s.opacityCutoff);
    m["curvflow.grid"] = grid.getName();
    m["curvflow.voxelSize"] = num(grid.voxelSize()[0]) + "," + num(grid.voxelSize()[1]) + "," +
                              num(grid.voxelSize()[2]);
    if (stats) {
        m["curvflow.seconds"] = num(stats->seconds);
        m["curvflow.samples"] = std::to_string(stats->samples);
        m["curvflow.rays"] = std::to_string(stats->rays);
        m["curvflow.hits"] = std::to_string(stats->hits);
        m["curvflow.outsideBand"] = std::to_string(stats->outsideBand);
        m["curvflow.transparentCells"] = std::to_string(stats->transparentCells);
        m["curvflow.inactiveCells"] = std::to_string(stats->inactiveCells);
        m["curvflow.lengthSkippedWorld"] = num(stats->lengthSkippedWorld);
        m["curvflow.lengthMarchedWorld"] = num(stats->lengthMarchedWorld);
        m["curvflow.threads"] = std::to_string(stats->threads);
    }
    return m;
}

}  // namespace curvflow::render
