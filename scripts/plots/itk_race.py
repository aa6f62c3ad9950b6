# SPDX-License-Identifier: Apache-2.0
"""Error against wall time, ours and ITK's, from `curvflow bench smooth` (race_curves.csv).

  scripts/plot itk_race OUT/race_curves.csv OUT

Writes itk_race.png and .svg: one panel per scene, the RMS distance (voxels) of the zero
crossing to the true shape against the cumulative wall time of the run (ms, log scale), from
iteration 1 on; ours at every iteration, ITK's at its snapshot iterations (to 5x ours). The
input's error is the dotted line. At equal error, the horizontal gap between two curves is
the speed ratio; at equal time, the vertical gap is the accuracy gained.
"""
import csv

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from common import save  # noqa: E402

# iso in blues, aniso in reds; ITK's filters black and grey, dashed
STYLE = {
    "iso": ("C0", "-", None),
    "iso/itk-schedule": ("#6baed6", "-", None),
    "aniso": ("C3", "-", None),
    "aniso/itk-schedule": ("#fb6a4a", "-", None),
    "aniso/itk-schedule+second": ("#fdae6b", "-", None),
    "itk-iso": ("k", "--", "o"),
    "itk-aniso": ("0.45", "--", "s"),
}


def plot(csv_path, out_dir):
    with open(csv_path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise SystemExit(f"plot: {csv_path}: no rows")
    scenes, series = [], {}
    for r in rows:
        if r["scene"] not in scenes:
            scenes.append(r["scene"])
        series.setdefault((r["scene"], r["method"]), []).append(
            (int(r["iteration"]), float(r["ms"]), float(r["rms_error_voxels"])))
    cols = min(2, len(scenes))
    nrows = (len(scenes) + cols - 1) // cols
    fig, axes = plt.subplots(nrows, cols, figsize=(6.2 * cols, 4.2 * nrows), squeeze=False)
    for i, scene in enumerate(scenes):
        ax = axes[i // cols][i % cols]
        input_err = None
        for (sc, method), pts in series.items():
            if sc != scene:
                continue
            pts.sort()
            if pts and pts[0][0] == 0:
                input_err = pts[0][2]
            later = [p for p in pts if p[0] > 0 and p[1] > 0]
            if not later:
                continue
            colour, ls, marker = STYLE.get(method, ("0.6", ":", None))
            ax.plot([p[1] for p in later], [p[2] for p in later], color=colour, ls=ls,
                    marker=marker, ms=3.5, lw=1.4, label=method)
            last = later[-1]
            ax.annotate(str(last[0]), (last[1], last[2]), textcoords="offset points",
                        xytext=(3, 2), fontsize=6, color=colour)
        if input_err is not None:
            ax.axhline(input_err, color="0.7", ls=":", lw=0.8, label="input")
        ax.set_xscale("log")
        ax.set_title(scene, fontsize=9)
        ax.set_xlabel("wall time of the run (ms, one thread)")
        ax.set_ylabel("RMS error to the true shape (voxels)")
        ax.grid(True, which="both", alpha=0.25)
        ax.legend(fontsize=6.5, loc="best")
    for j in range(len(scenes), nrows * cols):
        axes[j // cols][j % cols].axis("off")
    fig.suptitle("curvflow against ITK 5.2's fourth-order filters: error against time "
                 "(numbers: the last iteration)", fontsize=10)
    fig.tight_layout()
    save(fig, out_dir, "itk_race")
