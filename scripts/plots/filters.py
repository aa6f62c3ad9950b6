# SPDX-License-Identifier: Apache-2.0
"""`curvflow experiment filters` charts, from filters.csv alone.

filters.png/.svg: left, RMS mean-curvature error against ns per probe (the speed-against-
accuracy chart) with the Pareto front (no other task both faster and more accurate) drawn as
a step line and the named sets labelled; right, every task's RMS error in rank order, the
named sets marked (where they fall in the search).
"""
import math

import matplotlib.pyplot as plt

from common import column, read_csv, save


def pareto_front(points):
    """Indices of the points (cost, error) that no other point dominates, by cost."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1]))
    front, best = [], math.inf
    for i in order:
        if points[i][1] < best:
            front.append(i)
            best = points[i][1]
    return front


def plot(csv_path, out_dir):
    rows = read_csv(csv_path)
    rms = column(rows, "rms_error")
    ns = column(rows, "ns_per_probe")
    kind = column(rows, "kind", str)
    label = column(rows, "label", str)
    support = column(rows, "support", int)
    ok = [i for i in range(len(rows)) if math.isfinite(rms[i]) and math.isfinite(ns[i])]
    front = [ok[j] for j in pareto_front([(ns[i], rms[i]) for i in ok])]

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(13, 5.5), gridspec_kw={"width_ratios": [1.25, 1]})
    design = [i for i in ok if kind[i] == "design"]
    named = [i for i in ok if kind[i] != "design"]
    ax.scatter([ns[i] for i in design], [rms[i] for i in design], s=12, color="0.55",
               label=f"designed 4-sample triples ({len(design)})", zorder=2)
    ax.scatter([ns[i] for i in named], [rms[i] for i in named], s=36, color="C3", marker="D",
               label="named sets", zorder=3)
    for i in named:
        ax.annotate(f"{label[i]} (S={support[i]})", (ns[i], rms[i]), textcoords="offset points",
                    xytext=(5, 4), fontsize=8, color="C3")
    fx = [ns[i] for i in front]
    fy = [rms[i] for i in front]
    ax.step(fx, fy, where="post", color="C0", lw=1.2, zorder=1)
    ax.scatter(fx, fy, s=60, facecolors="none", edgecolors="C0", lw=1.3,
               label=f"Pareto front ({len(front)})", zorder=4)
    for i in front:
        if kind[i] == "design":
            ax.annotate(label[i], (ns[i], rms[i]), textcoords="offset points", xytext=(5, -10),
                        fontsize=7, color="C0")
    ax.set_yscale("log")
    ax.set_xlabel("ns per probe (value, gradient, Hessian + mean curvature; one thread)")
    ax.set_ylabel("RMS error of mean curvature (1/world)")
    ax.set_title("accuracy against cost", fontsize=10)
    ax.grid(True, which="both", color="0.92")
    ax.legend(fontsize=8, loc="upper right")

    order = sorted(ok, key=lambda i: rms[i])
    ax2.plot(range(1, len(order) + 1), [rms[i] for i in order], color="0.5", lw=1)
    for r, i in enumerate(order, start=1):
        if kind[i] != "design":
            ax2.scatter([r], [rms[i]], s=30, color="C3", marker="D", zorder=3)
            ax2.annotate(f"{label[i]} #{r}", (r, rms[i]), textcoords="offset points",
                         xytext=(5, -3), fontsize=8, color="C3")
    ax2.set_yscale("log")
    ax2.set_xlabel("rank")
    ax2.set_ylabel("RMS error of mean curvature (1/world)")
    ax2.set_title("every task by error", fontsize=10)
    ax2.grid(True, which="both", color="0.92")
    fig.suptitle(f"Marschner–Lobb mean curvature, {len(ok)} filter sets", fontsize=11)
    fig.tight_layout()
    save(fig, out_dir, "filters")
