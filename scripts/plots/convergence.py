# SPDX-License-Identifier: Apache-2.0
"""Charts of `curvflow experiment convergence`, curvature part, from curvature.csv alone.

convergence.png/svg: RMS error against grid spacing h (log-log), one row per field, one column
per measure, one line per filter set, with dashed h^2 and h^4 reference slopes.
convergence_speed.png/svg: the speed-against-accuracy companion: RMS error at the finest h
against ns per probe (probe + measures, one thread; the median over the spacings, which is
steadier than one run's time), one point per filter set, the Pareto front joined.
"""
import math
from collections import OrderedDict

import matplotlib.pyplot as plt
from matplotlib.ticker import FixedLocator, NullLocator

from common import read_csv, save

MEASURES = ["k1", "k2", "mean", "gauss", "flowline"]
MARKERS = "osD^vP*Xh<>"


def _series(rows):
    """{field: {filters: {measure: [(h, rms, ns), ...] sorted by h}}} in first-seen order."""
    data = OrderedDict()
    for r in rows:
        f, s, m = r["field"], r["filters"], r["measure"]
        data.setdefault(f, OrderedDict()).setdefault(s, {}).setdefault(m, []).append(
            (float(r["h"]), float(r["rms_error"]), float(r["ns_per_probe"])))
    for f in data.values():
        for s in f.values():
            for m in s:
                s[m].sort()
    return data


def _sets(data):
    sets = []
    for f in data.values():
        for s in f:
            if s not in sets:
                sets.append(s)
    return sets


def _positive(v):
    return v if v > 0 and math.isfinite(v) else float("nan")


def _h_ticks(ax, hs):
    """Ticks at the spacings themselves ("0.1", "0.05", ...) instead of crowded minor labels."""
    hs = sorted(set(hs))
    ax.xaxis.set_major_locator(FixedLocator(hs))
    ax.xaxis.set_minor_locator(NullLocator())
    ax.set_xticklabels([f"{h:g}" for h in hs], fontsize=7)


def _legend_and_title(fig, axes, title):
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.suptitle(title, fontsize=10, y=0.995)
    fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.972),
               ncol=min(len(labels), 9), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 0.935))


def _median(v):
    v = sorted(v)
    return v[len(v) // 2]


def plot(csv_path, out_dir):
    rows = read_csv(csv_path)
    data = _series(rows)
    sets = _sets(data)
    measures = [m for m in MEASURES if any(m in s for f in data.values() for s in f.values())]
    style = {s: (f"C{i % 10}", MARKERS[i % len(MARKERS)]) for i, s in enumerate(sets)}

    # error against h
    nf, nm = len(data), len(measures)
    fig, axes = plt.subplots(nf, nm, figsize=(3.2 * nm + 1.5, 2.7 * nf + 0.8), squeeze=False)
    for i, (field, by_set) in enumerate(data.items()):
        for j, m in enumerate(measures):
            ax = axes[i][j]
            hs_all, es_all = [], []
            for s, by_m in by_set.items():
                if m not in by_m:
                    continue
                hs = [p[0] for p in by_m[m]]
                es = [_positive(p[1]) for p in by_m[m]]
                c, mk = style[s]
                ax.loglog(hs, es, marker=mk, color=c, ms=4, lw=1.2, label=s)
                hs_all += hs
                es_all += [e for e in es if math.isfinite(e)]
            if hs_all and es_all:  # reference slopes through the median error at the coarsest h
                h_lo, h_hi = min(hs_all), max(hs_all)
                e_ref = sorted(es_all)[len(es_all) // 2]
                for order, ls in ((2, "--"), (4, ":")):
                    ax.loglog([h_lo, h_hi], [e_ref * (h_lo / h_hi) ** order, e_ref], ls,
                              color="0.45", lw=0.9, label=f"$h^{order}$" if i == 0 and j == 0 else None)
            if hs_all:
                _h_ticks(ax, hs_all)
            ax.grid(True, which="both", color="0.9", lw=0.5)
            if i == 0:
                ax.set_title(m)
            if j == 0:
                ax.set_ylabel(f"{field}\nRMS error")
            if i == nf - 1:
                ax.set_xlabel("h (world units)")
    _legend_and_title(fig, axes, "curvature error against grid spacing h (one line per filter "
                      "set; dashed: slope 2, dotted: slope 4)")
    save(fig, out_dir, "convergence")
    plt.close(fig)

    # error at the finest h against cost
    fig, axes = plt.subplots(nf, nm, figsize=(3.2 * nm + 1.5, 2.7 * nf + 0.8), squeeze=False)
    for i, (field, by_set) in enumerate(data.items()):
        for j, m in enumerate(measures):
            ax = axes[i][j]
            pts = []
            for s, by_m in by_set.items():
                if m not in by_m:
                    continue
                e = _positive(by_m[m][0][1])  # finest h
                ns = _median([p[2] for p in by_m[m]])
                c, mk = style[s]
                ax.loglog([ns], [e], marker=mk, color=c, ms=6, ls="none", label=s)
                if math.isfinite(e):
                    pts.append((ns, e))
            front, best = [], float("inf")
            for ns, e in sorted(pts):  # Pareto front: no cheaper set is as accurate
                if e < best:
                    front.append((ns, e))
                    best = e
            if len(front) > 1:
                ax.loglog([p[0] for p in front], [p[1] for p in front], "-", color="0.6", lw=0.8,
                          zorder=0, label="Pareto front" if i == 0 and j == 0 else None)
            ax.grid(True, which="both", color="0.9", lw=0.5)
            if i == 0:
                ax.set_title(m)
            if j == 0:
                ax.set_ylabel(f"{field}\nRMS error at finest h")
            if i == nf - 1:
                ax.set_xlabel("ns per probe (one thread)")
    _legend_and_title(fig, axes, "speed against accuracy: curvature error at the finest h "
                      "against probe cost (median ns over the spacings)")
    save(fig, out_dir, "convergence_speed")
    plt.close(fig)
