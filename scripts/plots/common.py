# SPDX-License-Identifier: Apache-2.0
"""Helpers shared by the chart modules of scripts/plot: CSV reading and atomic PNG + SVG saving."""
import csv
import os
import tempfile


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise SystemExit(f"plot: {path}: no rows")
    return rows


def column(rows, name, kind=float):
    try:
        return [kind(r[name]) for r in rows]
    except KeyError:
        raise SystemExit(f"plot: no column '{name}' (have: {', '.join(rows[0].keys())})")


def save(fig, out_dir, stem):
    for ext in ("png", "svg"):
        fd, tmp = tempfile.mkstemp(dir=out_dir, prefix=f".{stem}.", suffix=f".{ext}")
        os.close(fd)
        try:
            fig.savefig(tmp, dpi=120, format=ext)
            os.chmod(tmp, 0o644)  # mkstemp makes it private; charts are ordinary outputs
            os.replace(tmp, os.path.join(out_dir, f"{stem}.{ext}"))
        except BaseException:
            os.unlink(tmp)
            raise
