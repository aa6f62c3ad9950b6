// SPDX-License-Identifier: Apache-2.0
/// @file experiments/cli/convergence_report.cc
/// @brief The curvature part's finisher of `curvflow experiment convergence`: the observed
/// orders log(e_h / e_{h/2}) / log 2 from curvature.csv alone (orders.csv, the report), beside
/// the order each filter set's kernels promise (curvature/kernel_properties.h).
#include "experiments/cli/convergence_report.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <limits>
#include <map>
#include <string>
#include <tuple>

#include "curvature/kernel.h"
#include "curvature/kernel_properties.h"
#include "curvature/util/atomic_file.h"
#include "experiments/common/options.h"
#include "experiments/common/sweep.h"

namespace curvflow::experiments::convergence {

namespace fs = std::filesystem;
using nlohmann::json;
using curvature::Measure;

namespace {

/// Accuracy (k-EF) of a set's three filters and the order its curvature should converge at.
/// Curvature uses the gradient and Hessian only, but each partial derivative is a tensor
/// product: d/dx = d1 (x) value (x) value, d2/dx2 = d2 (x) value (x) value, d2/dxdy =
/// d1 (x) d1 (x) value, so the value filter's accuracy enters too: min(k(value), k(d1), k(d2)).
struct Promise {
    int value = 0, d1 = 0, d2 = 0;
    curvature::KernelProperties d1Props, d2Props;
    int order() const { return std::min({value, d1, d2}); }
};

Promise promiseOf(const std::string& set) {
    const curvature::FilterSet fs = curvature::FilterSet::fromSpec(set);
    Promise p;
    p.value = curvature::computeProperties(fs.value).accuracy;
    p.d1Props = curvature::computeProperties(fs.d1);
    p.d2Props = curvature::computeProperties(fs.d2);
    p.d1 = p.d1Props.accuracy;
    p.d2 = p.d2Props.accuracy;
    return p;
}

/// "0.0833 (constant)" / "0.12 (varies with t)": the leading error coefficient of a filter.
std::string leadingText(const curvature::KernelProperties& k) {
    std::ostringstream o;
    o << "a" << k.derivativeOrder + k.accuracy << " = " << std::setprecision(3) << k.leadingError
      << (k.leadingErrorConstant ? " (constant)" : " (varies with t)");
    return o.str();
}

std::string joinRow(const CsvRow& row) {
    std::string s;
    for (const auto& c : row.cells()) s += (s.empty() ? "" : ",") + c;
    return s + "\n";
}

std::string fmt(double v, int precision = 3) {
    if (!std::isfinite(v)) return "n/a";
    std::ostringstream o;
    o << std::setprecision(precision) << v;
    return o.str();
}

/// curvature.csv as series: (field, filters, measure) -> level -> (h, rms, max, ns), with
/// the fields and filter sets in the order they first appear.
struct Series {
    struct Cell {
        double h, rms, max, ns;
    };
    using Key = std::tuple<std::string, std::string, std::string>;
    std::map<Key, std::map<int, Cell>> cells;
    std::vector<std::string> fieldOrder, setOrder;
    std::map<std::string, Promise> promises;  ///< per filter set
};

Series readSeries(const CsvTable& table) {
    Series s;
    for (std::size_t r = 0; r < table.rows.size(); ++r) {
        const std::string f = table.text(r, "field"), set = table.text(r, "filters");
        if (std::find(s.fieldOrder.begin(), s.fieldOrder.end(), f) == s.fieldOrder.end())
            s.fieldOrder.push_back(f);
        if (std::find(s.setOrder.begin(), s.setOrder.end(), set) == s.setOrder.end())
            s.setOrder.push_back(set);
        s.cells[{f, set, table.text(r, "measure")}][static_cast<int>(table.number(r, "level"))] = {
            table.number(r, "h"), table.number(r, "rms_error"), table.number(r, "max_error"),
            table.number(r, "ns_per_probe")};
    }
    for (const auto& set : s.setOrder) s.promises[set] = promiseOf(set);
    return s;
}

/// orders.csv: the observed order of every successive pair of spacings; `finest` marks the
/// last pair.
void writeOrders(const fs::path& dir, const Series& series, Manifest& manifest) {
    std::string ordersCsv =
        "field,filters,measure,h_coarse,h_fine,rms_coarse,rms_fine,order_rms,order_max,finest,"
        "value_kef,d1_kef,d2_kef,promised_order\n";
    for (const auto& [key, levels] : series.cells) {
        const Promise& pr = series.promises.at(std::get<1>(key));
        for (auto it = levels.begin(); it != levels.end(); ++it) {
            auto next = std::next(it);
            if (next == levels.end()) break;
            const Series::Cell& a = it->second;
            const Series::Cell& b = next->second;
            const double lh = std::log(a.h / b.h);
            const double orms = std::log(a.rms / b.rms) / lh;
            const double omax = std::log(a.max / b.max) / lh;
            const bool last = std::next(next) == levels.end();
            ordersCsv += joinRow(CsvRow() << std::get<0>(key) << std::get<1>(key)
                                          << std::get<2>(key) << a.h << b.h << a.rms << b.rms
                                          << orms << omax << last << pr.value << pr.d1 << pr.d2
                                          << pr.order());
        }
    }
    writeFileAtomically(dir / "orders.csv", ordersCsv);
    manifest.addOutput(dir / "orders.csv");
}

/// The report's introduction: what is measured, against what, and the fields.
void reportIntroduction(std::ostringstream& report, const CsvTable& table, bool charts) {
    report << "# Convergence of measured curvature\n\n"
           << "Absolute RMS error (1/world; Gaussian 1/world^2) over " << table.text(0, "points")
           << " seeded points on each surface, the same world points at every spacing h; the "
              "reference is the measure code fed with the field's exact gradient and Hessian. "
              "Observed order p = log(e_h / e_h') / log(h / h') for each successive pair of "
              "spacings, coarse to fine (the last one is the finest pair; all of them in "
              "orders.csv). Promised: min(k-EF of value, d1, d2) from the kernel tables: "
              "curvature uses the gradient and Hessian only, but every partial derivative is a "
              "tensor product with the value filter along the other axes (d/dx = d1 x value x "
              "value, d2/dxdy = d1 x d1 x value), so a 2-EF value filter (the B-splines') caps "
              "the order at 2 whatever d1 and d2 promise. A finest-pair order more than 0.3 below the promise is marked "
              "with *.\n\n"
           << "Fields: sphere (SDF, r = " << kSphereRadius << "), torus (SDF, R = " << kTorusMajor
           << ", r = " << kTorusMinor << ", tilted axis), ellipsoid (ellipsoidal radius |y| - 1, "
           << "semi-axes 0.7, 0.5, 0.35), marschner-lobb (fM = 6, alpha = 0.25, isovalue 0.5, "
              "|x|, |y| <= 0.6), each stored as float32 on a dense lattice. The sphere's and "
              "torus's exact flowline curvature is 0 (an SDF's flowlines are straight), so their "
              "flowline error is the measured flowline curvature itself.\n\n";
    if (!charts) report << "(charts not made: python3 with matplotlib not found)\n\n";
    else
        report << "![error against h](convergence.png)\n\n"
               << "![error against cost](convergence_speed.png)\n\n";
}

/// The table of what each filter set's kernels promise.
void reportPromises(std::ostringstream& report, const Series& series) {
    report << "## Kernel promises\n\n"
           << "| filters | value k-EF | d1 k-EF | d2 k-EF | promised order | d1 leading error | "
              "d2 leading error |\n|---|---|---|---|---|---|---|\n";
    for (const auto& s : series.setOrder) {
        const Promise& p = series.promises.at(s);
        report << "| " << s << " | " << p.value << " | " << p.d1 << " | " << p.d2 << " | "
               << p.order() << " | " << leadingText(p.d1Props) << " | "
               << leadingText(p.d2Props) << " |\n";
    }
}

/// One table per field of the observed orders, coarse pair to finest pair; the finest-pair
/// orders go to `finest` (field -> set -> measure). @return how many are more than 0.3 below
/// their promise
int reportObservedOrders(std::ostringstream& report, const Series& series, json& finest) {
    auto median = [](std::vector<double> v) {
        if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
        std::sort(v.begin(), v.end());
        return v[v.size() / 2];
    };
    auto levelsOf = [&](const Series::Key& key) -> const std::map<int, Series::Cell>& {
        static const std::map<int, Series::Cell> none;
        const auto it = series.cells.find(key);
        return it == series.cells.end() ? none : it->second;
    };
    report << "\n## Observed orders (RMS error), coarse pair to finest pair\n\n";
    int below = 0;
    for (const auto& f : series.fieldOrder) {
        std::vector<double> hs;
        for (const auto& [key, levels] : series.cells)
            if (std::get<0>(key) == f && levels.size() > hs.size()) {
                hs.clear();
                for (const auto& [l, c] : levels) hs.push_back(c.h);
            }
        report << "### " << f << " (h =";
        for (std::size_t i = 0; i < hs.size(); ++i) report << (i ? ", " : " ") << fmt(hs[i], 4);
        report << ")\n\n| filters | promised |";
        for (Measure m : comparedMeasures()) report << ' ' << curvature::name(m) << " |";
        report << " mean rms at finest h | ns/probe (median over h) |\n|---|---|";
        for (std::size_t i = 0; i < comparedMeasures().size(); ++i) report << "---|";
        report << "---|---|\n";
        for (const auto& s : series.setOrder) {
            const int promised = series.promises.at(s).order();
            report << "| " << s << " | " << promised << " |";
            for (Measure m : comparedMeasures()) {
                const std::string mn(curvature::name(m));
                const auto& levels = levelsOf({f, s, mn});
                std::string cell;
                double last = std::numeric_limits<double>::quiet_NaN();
                for (auto it = levels.begin(); it != levels.end() && std::next(it) != levels.end();
                     ++it) {
                    const Series::Cell& a = it->second;
                    const Series::Cell& b = std::next(it)->second;
                    last = std::log(a.rms / b.rms) / std::log(a.h / b.h);
                    cell += (cell.empty() ? "" : " / ") + fmt(last, 3);
                }
                if (std::isfinite(last) && last < promised - 0.3) {
                    cell += "*";
                    ++below;
                }
                report << ' ' << (cell.empty() ? "n/a" : cell) << " |";
                finest[f][s][mn] = std::isfinite(last) ? json(last) : json();
            }
            const auto& mean = levelsOf({f, s, "mean"});
            std::vector<double> ns;
            for (const auto& [l, c] : mean) ns.push_back(c.ns);
            report << ' ' << (mean.empty() ? "n/a" : fmt(std::prev(mean.end())->second.rms, 3))
                   << " | " << fmt(median(ns), 4) << " |\n";
        }
        report << '\n';
    }
    return below;
}

}  // namespace

void finishCurvature(const fs::path& dir, Manifest& manifest, std::ostringstream& report) {
    const fs::path csv = dir / (std::string(kTable) + ".csv");
    if (!fs::exists(csv)) return;
    const CsvTable table = readCsv(csv);
    if (table.rows.empty()) return;
    const Series series = readSeries(table);
    writeOrders(dir, series, manifest);
    const bool charts = runPlot("convergence", csv, dir);
    if (charts) {
        for (const char* stem : {"convergence", "convergence_speed"})
            for (const char* ext : {".png", ".svg"})
                manifest.addOutput(dir / (std::string(stem) + ext));
    }
    reportIntroduction(report, table, charts);
    reportPromises(report, series);
    json resultsOrders = json::object();
    const int below = reportObservedOrders(report, series, resultsOrders);
    report << below << " finest-pair orders are more than 0.3 below their promise (*). Where the "
              "error is already near float32 rounding (relative error ~1e-7 on the sphere, "
              "~1e-4 on Marschner-Lobb, whose values are ~0.5 rather than ~0) or the finest "
              "pair is not yet asymptotic (Marschner-Lobb's folds), see the chart.\n\n";
    manifest.results()["curvature_orders_finest"] = resultsOrders;
    manifest.results()["curvature_orders_below_promise"] = below;
}

}  // namespace curvflow::experiments::convergence
