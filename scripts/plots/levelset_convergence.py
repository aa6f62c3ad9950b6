# SPDX-License-Identifier: Apache-2.0
"""Charts of the level-set part of `curvflow experiment convergence`, from its CSV files alone.

  scripts/plot levelset_convergence OUT/levelset_mcf.csv OUT

Reads levelset_mcf.csv and, beside it, levelset_drift.csv and levelset_edges.csv (a table
without rows is skipped). Writes, each as PNG and SVG:
  levelset_mcf        |radius error| against dx (log-log) with the observed orders
  levelset_mcf_speed  |radius error| against wall time of the run
  levelset_drift      isotropic flow's radius drift on a clean sphere against resolution
  levelset_drift_speed  |drift| against wall time per iteration
  levelset_edges      face and edge RMS distance to the clean csg against conductance mu
  levelset_edges_speed  the same errors against wall time per iteration
"""
import csv
import math
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from common import save  # noqa: E402


def _rows(path):
    if not os.path.exists(path):
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _col(rows, name, kind=float):
    try:
        return [kind(r[name]) for r in rows]
    except KeyError:
        raise SystemExit(f"plot: no column '{name}' (have: {', '.join(rows[0].keys())})")


def _orders(dx, err):
    out = []
    for i in range(len(dx) - 1):
        a, b = abs(err[i]), abs(err[i + 1])
        out.append(math.log(a / b) / math.log(dx[i] / dx[i + 1]) if a > 0 and b > 0 else math.nan)
    return out


MEASURES = [("error_mean", "zero crossing (mean distance)", "C0", "o"),
            ("error_volume", "enclosed volume", "C1", "s"),
            ("error_area", "area", "C2", "^")]


def mcf(rows, out_dir):
    rows = sorted(rows, key=lambda r: -float(r["dx"]))
    dx = _col(rows, "dx")
    vox = _col(rows, "voxels", int)
    T = float(rows[0]["time"])
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    for name, label, colour, marker in MEASURES:
        err = [abs(e) for e in _col(rows, name)]
        orders = _orders(dx, err)
        text = ", ".join(f"{p:.2f}" for p in orders)
        ax.loglog(dx, err, marker=marker, color=colour, label=f"radius from {label}: orders {text}")
    for name, label, colour, marker in MEASURES:
        init = [abs(e) for e in _col(rows, "initial_" + name)]
        ax.loglog(dx, init, ls=":", marker=marker, ms=3, color=colour, alpha=0.6,
                  label=f"{label} at t = 0 (the measure's own error)")
    # reference slopes through the coarsest zero-crossing error
    e0 = abs(float(rows[0]["error_mean"])) or 1e-6
    for p, ls in ((1, "--"), (2, "-.")):
        ax.loglog(dx, [e0 * (d / dx[0]) ** p for d in dx], color="0.6", ls=ls, lw=0.8,
                  label=f"slope {p}")
    for d, v, e in zip(dx, vox, [abs(x) for x in _col(rows, "error_mean")]):
        ax.annotate(f"{v}", (d, e), textcoords="offset points", xytext=(4, 4), fontsize=7)
    ax.set_xlabel("dx (world units; sphere radius 1)")
    ax.set_ylabel("|r(T) - sqrt(1 - 4T)| (world units)")
    ax.set_title(f"sphere under mean-curvature flow to T = {T:g}", fontsize=10)
    ax.legend(fontsize=7)
    ax.grid(True, which="both", lw=0.3)
    fig.tight_layout()
    save(fig, out_dir, "levelset_mcf")
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    secs = _col(rows, "seconds")
    for name, label, colour, marker in MEASURES:
        err = [abs(e) for e in _col(rows, name)]
        ax.loglog(secs, err, marker=marker, color=colour, label=f"radius from {label}")
    for s, v, e in zip(secs, vox, [abs(x) for x in _col(rows, "error_mean")]):
        ax.annotate(f"{v} voxels", (s, e), textcoords="offset points", xytext=(4, 4), fontsize=7)
    ax.set_xlabel("wall time of the run (s)")
    ax.set_ylabel("|radius error| (world units)")
    ax.set_title("mean-curvature flow: accuracy against wall time", fontsize=10)
    ax.legend(fontsize=7)
    ax.grid(True, which="both", lw=0.3)
    fig.tight_layout()
    save(fig, out_dir, "levelset_mcf_speed")
    plt.close(fig)


def drift(rows, out_dir):
    rows = sorted(rows, key=lambda r: int(r["voxels"]))
    vox = _col(rows, "voxels", int)
    d = _col(rows, "drift_voxels")
    it = rows[0]["iterations"]
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.plot(vox, d, marker="o", color="C0", label="radius drift (voxels)")
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set_xscale("log", base=2)
    ax.set_xticks(vox)
    ax.set_xticklabels([str(v) for v in vox])
    ax.set_xlabel("voxels across the sphere's diameter")
    ax.set_ylabel("mean radius change (voxels)")
    ax.set_title(f"isotropic flow on a clean sphere: drift over {it} iterations", fontsize=10)
    for v, y, vc in zip(vox, d, _col(rows, "volume_change")):
        ax.annotate(f"volume {100 * vc:+.3f}%", (v, y), textcoords="offset points",
                    xytext=(4, 6), fontsize=7)
    ax.grid(True, lw=0.3)
    fig.tight_layout()
    save(fig, out_dir, "levelset_drift")
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    spi = _col(rows, "seconds_per_iteration")
    ax.loglog(spi, [max(abs(x), 1e-6) for x in d], marker="o", color="C0")
    for s, v, y in zip(spi, vox, d):
        ax.annotate(f"{v} voxels", (s, max(abs(y), 1e-6)), textcoords="offset points",
                    xytext=(4, 4), fontsize=7)
    ax.set_xlabel("wall time per iteration (s)")
    ax.set_ylabel("|radius drift| (voxels)")
    ax.set_title("isotropic flow on a clean sphere: drift against cost", fontsize=10)
    ax.grid(True, which="both", lw=0.3)
    fig.tight_layout()
    save(fig, out_dir, "levelset_drift_speed")
    plt.close(fig)


def edges(rows, out_dir):
    aniso = sorted([r for r in rows if r["method"] == "aniso"], key=lambda r: float(r["conductance"]))
    iso = [r for r in rows if r["method"] != "aniso"]
    first = rows[0]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4))
    ax = axes[0]
    if aniso:
        mu = _col(aniso, "conductance")
        ax.semilogx(mu, _col(aniso, "face_rms"), marker="o", color="C0", label="faces (noise left)")
        ax.semilogx(mu, _col(aniso, "edge_rms"), marker="s", color="C3",
                    label="near edges (crease lost)")
    for r in iso:
        ax.axhline(float(r["face_rms"]), color="C0", ls="--", lw=0.9, label="iso: faces")
        ax.axhline(float(r["edge_rms"]), color="C3", ls="--", lw=0.9, label="iso: near edges")
    ax.axhline(float(first["face_rms_before"]), color="C0", ls=":", lw=0.9,
               label="noisy input: faces")
    ax.axhline(float(first["edge_rms_before"]), color="C3", ls=":", lw=0.9,
               label="noisy input: near edges")
    ax.axhline(float(first["face_rms_clean"]), color="0.7", ls="-.", lw=0.9,
               label="clean discretisation: faces")
    ax.set_xlabel("conductance mu (normal turn per voxel)")
    ax.set_ylabel("RMS distance to the clean shape (voxels)")
    ax.set_title(f"anisotropic flow, csg {first['voxels']} voxels, noise {first['noise_voxels']}, "
                 f"{first['iterations']} iterations", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(True, which="both", lw=0.3)
    ax = axes[1]
    if aniso:
        mu = _col(aniso, "conductance")
        ax.semilogx(mu, _col(aniso, "convex_offset"), marker="o", color="C2",
                    label="convex edges and rims")
        ax.semilogx(mu, _col(aniso, "concave_offset"), marker="v", color="C4", label="concave rims")
    for r in iso:
        ax.axhline(float(r["convex_offset"]), color="C2", ls="--", lw=0.9, label="iso: convex")
        ax.axhline(float(r["concave_offset"]), color="C4", ls="--", lw=0.9, label="iso: concave")
    ax.axhline(float(first["convex_offset_clean"]), color="0.7", ls="-.", lw=0.9,
               label="clean discretisation: convex")
    ax.set_xlabel("conductance mu")
    ax.set_ylabel("|zero crossing - true edge| along the bisector (voxels)")
    ax.set_title("edge rounding at the crease samples (0 = sharp)", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(True, which="both", lw=0.3)
    fig.tight_layout()
    save(fig, out_dir, "levelset_edges")
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4))
    for ax, name, label in ((axes[0], "face_rms", "face RMS (voxels)"),
                            (axes[1], "edge_rms", "near-edge RMS (voxels)")):
        pts = aniso + iso
        spi = _col(pts, "seconds_per_iteration")
        err = _col(pts, name)
        ax.scatter(spi[:len(aniso)], err[:len(aniso)], color="C0", label="aniso")
        if iso:
            ax.scatter(spi[len(aniso):], err[len(aniso):], color="C3", marker="s", label="iso")
        for s, e, r in zip(spi, err, pts):
            tag = f"mu={float(r['conductance']):g}" if r["method"] == "aniso" else "iso"
            ax.annotate(tag, (s, e), textcoords="offset points", xytext=(4, 3), fontsize=7)
        ax.set_xlabel("wall time per iteration (s)")
        ax.set_ylabel(label)
        ax.legend(fontsize=7)
        ax.grid(True, lw=0.3)
    fig.suptitle("edge retention: error against cost", fontsize=10)
    fig.tight_layout()
    save(fig, out_dir, "levelset_edges_speed")
    plt.close(fig)


def plot(csv_path, out_dir):
    folder = os.path.dirname(os.path.abspath(csv_path))
    done = 0
    tables = ((csv_path, mcf), (os.path.join(folder, "levelset_drift.csv"), drift),
              (os.path.join(folder, "levelset_edges.csv"), edges))
    for path, fn in tables:
        rows = _rows(path)
        if rows:
            fn(rows, out_dir)
            done += 1
    if not done:
        raise SystemExit(f"plot: {csv_path}: no level-set rows")
