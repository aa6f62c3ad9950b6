# SPDX-License-Identifier: Apache-2.0
"""Stable/unstable chart of the stability part of `curvflow experiment convergence`.

  scripts/plot stability OUT/stability.csv OUT

Writes, each as PNG and SVG:
  stability        left: evolver x dt factor grid (green dot bounded, red cross diverged,
                   orange triangle collapsed; the number is the energy rise: the largest
                   ratio of the energy to its running minimum, what the run tests);
                   right: that rise against the factor
  stability_speed  simulated time gained per second of wall time against the factor (what a
                   larger step buys), failures marked
"""
import csv

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from common import save  # noqa: E402

STYLE = {"ok": ("C2", "o", "bounded"), "diverged": ("C3", "X", "diverged"),
         "collapsed": ("C1", "^", "collapsed")}


def plot(csv_path, out_dir):
    with open(csv_path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise SystemExit(f"plot: {csv_path}: no rows")
    methods = []
    for r in rows:
        if r["method"] not in methods:
            methods.append(r["method"])
    factors = sorted({float(r["factor"]) for r in rows})
    fx = {f: i for i, f in enumerate(factors)}
    my = {m: i for i, m in enumerate(methods)}

    fig, axes = plt.subplots(1, 2, figsize=(11.5, 0.9 * len(methods) + 3.2),
                             gridspec_kw={"width_ratios": [1.1, 1]})
    ax = axes[0]
    seen = set()
    for r in rows:
        colour, marker, label = STYLE.get(r["status"], ("0.5", "s", r["status"]))
        x, y = fx[float(r["factor"])], my[r["method"]]
        ax.scatter([x], [y], s=220, color=colour, marker=marker,
                   label=None if r["status"] in seen else label, zorder=3)
        seen.add(r["status"])
        ratio = float(r["energy_rise"])
        text = f"{ratio:.3g}" if ratio == ratio and ratio < 1e4 else ">1e4"
        ax.annotate(text, (x, y), textcoords="offset points", xytext=(0, -19), ha="center",
                    fontsize=7)
    if 1.0 in fx:
        ax.axvline(fx[1.0], color="0.6", ls="--", lw=0.8, zorder=0)
    ax.set_xticks(range(len(factors)))
    ax.set_xticklabels([f"{f:g}x" for f in factors])
    ax.set_yticks(range(len(methods)))
    ax.set_yticklabels(methods)
    ax.set_ylim(len(methods) - 0.5, -0.7)
    ax.set_xlim(-0.5, len(factors) - 0.5)
    ax.set_xlabel("dt / stableDt()")
    it = rows[0]["iterations"] if rows else "?"
    ax.set_title("bounded or not (number: energy rise over its running minimum)", fontsize=9)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, -0.16), ncol=3)
    ax = axes[1]
    for m in methods:
        pts = sorted([r for r in rows if r["method"] == m], key=lambda r: float(r["factor"]))
        f = [float(r["factor"]) for r in pts]
        e = [min(float(r["energy_rise"]), 1e6) for r in pts]
        line, = ax.loglog(f, e, label=m, lw=1)
        for fi, ei, r in zip(f, e, pts):
            colour, marker, _ = STYLE.get(r["status"], ("0.5", "s", ""))
            ax.scatter([fi], [ei], color=colour, marker=marker, s=40, zorder=3)
    ax.axvline(1.0, color="0.6", ls="--", lw=0.8)
    ax.axhline(1.0, color="0.6", lw=0.6)
    ax.set_xlabel("dt / stableDt()")
    ax.set_ylabel("largest energy / running minimum")
    ax.set_title("energy rise (1 = the energy never rose; the run stops as diverged\n"
                 "once it passes 1 + --stability-energy-growth)", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(True, which="both", lw=0.3)
    fig.suptitle(f"stability of the evolvers on {rows[0].get('scene', '?')}, "
                 f"at most {it} iterations", fontsize=10)
    fig.tight_layout()
    save(fig, out_dir, "stability")
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    for m in methods:
        pts = sorted([r for r in rows if r["method"] == m], key=lambda r: float(r["factor"]))
        f, rate = [], []
        for r in pts:
            spi = float(r["seconds_per_iteration"])
            f.append(float(r["factor"]))
            rate.append(float(r["dt"]) / spi if spi > 0 else float("nan"))
        ax.loglog(f, rate, label=m, lw=1)
        for fi, ri, r in zip(f, rate, pts):
            colour, marker, _ = STYLE.get(r["status"], ("0.5", "s", ""))
            ax.scatter([fi], [ri], color=colour, marker=marker, s=40, zorder=3)
    ax.axvline(1.0, color="0.6", ls="--", lw=0.8)
    ax.set_xlabel("dt / stableDt()")
    ax.set_ylabel("simulated time per wall second (world units$^2$/s)")
    ax.set_title("what a larger step buys (marker: bounded / diverged / collapsed)", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(True, which="both", lw=0.3)
    fig.tight_layout()
    save(fig, out_dir, "stability_speed")
    plt.close(fig)
