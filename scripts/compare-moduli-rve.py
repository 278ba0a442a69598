#!/usr/bin/env python3
"""Compares the moduli of two RVE studies (`sinter moduli` with [rve]) run by run at equal
density: for each run of PATH present in both (moduli-<run>.csv), η_v and η_s of B over A at 10
densities across their common range (linear interpolation of ln η in ρ), and the median and
largest |B/A − 1|. Used for the mass-scale halving check (docs/rve.md):

    python3 scripts/compare-moduli-rve.py runs/moduli-rve runs/moduli-rve-half-mass die

With --seed-mean, the runs of one path and pressure are first averaged over their seeds (the
geometric mean of η at equal density over the seeds' common range; each study may have its own
seeds): the size check with the seeds' scatter averaged out (docs/rve.md),

    python3 scripts/compare-moduli-rve.py runs/moduli-rve-die runs/moduli-rve-4000 die --seed-mean

PATH `MPa` compares the die specimen's studies instead (`sinter moduli` without [rve]: its
moduli-<P>MPa.csv), e.g. the die specimen's halving check (docs/dem.md):

    python3 scripts/compare-moduli-rve.py runs/moduli runs/moduli-half-mass MPa
"""
import csv
import math
import os
import sys


def curve(path, col):
    rows = list(csv.DictReader(open(path)))
    pts = sorted((float(r["relative_density"]), float(r[col])) for r in rows if r[col] not in ("", "NaN", "nan") and float(r[col]) > 0)
    out = []
    for x, y in pts:
        if not out or x > out[-1][0] + 1e-9:
            out.append((x, y))
    return out


def at(c, x):
    for (x0, y0), (x1, y1) in zip(c, c[1:]):
        if x0 <= x <= x1:
            w = (x - x0) / (x1 - x0)
            return math.exp((1 - w) * math.log(y0) + w * math.log(y1))
    return None


def seed_mean(curves):
    """The geometric mean of curves at 40 densities across their common range."""
    lo, hi = max(c[0][0] for c in curves), min(c[-1][0] for c in curves)
    if hi <= lo:
        return []
    xs = [lo + (hi - lo) * k / 39 for k in range(40)]
    return [(x, math.exp(sum(math.log(at(c, x)) for c in curves) / len(curves))) for x in xs]


def is_run(name, path):
    """A moduli CSV of the run kind PATH: moduli-PATH-*.csv (RVE), or moduli-<P>MPa.csv (die, PATH `MPa`)."""
    if not name.endswith(".csv"):
        return False
    if path == "MPa":
        p = name[len("moduli-") : -len("MPa.csv")]
        return name.startswith("moduli-") and name.endswith("MPa.csv") and p.replace(".", "", 1).isdigit()
    return name.startswith(f"moduli-{path}-")


def groups(d, path):
    """moduli-PATH-PMPa-sN.csv files of a study by run name without the seed."""
    out = {}
    for name in sorted(os.listdir(d)):
        if name.startswith(f"moduli-{path}-") and name.endswith(".csv"):
            out.setdefault(name[: name.rindex("-s")], []).append(os.path.join(d, name))
    return out


def main_seed_mean(a, b, path):
    worst = 0.0
    ga, gb = groups(a, path), groups(b, path)
    for key in sorted(set(ga) & set(gb)):
        line = [f"{key[len('moduli-'):]} ({len(ga[key])} seeds against {len(gb[key])})"]
        for col in ("eta_v_pa_s", "eta_s_pa_s"):
            ca = seed_mean([curve(f, col) for f in ga[key]])
            cb = seed_mean([curve(f, col) for f in gb[key]])
            lo, hi = (max(ca[0][0], cb[0][0]), min(ca[-1][0], cb[-1][0])) if ca and cb else (1, 0)
            if hi <= lo:
                line.append(f"{col}: no common density range")
                continue
            d = sorted(abs(at(cb, x) / at(ca, x) - 1) for x in (lo + (hi - lo) * (k + 0.5) / 10 for k in range(10)))
            worst = max(worst, d[-1])
            line.append(f"{col}: rho {lo:.4f}..{hi:.4f}, |B/A - 1| median {100 * 0.5 * (d[4] + d[5]):.2f} %, max {100 * d[-1]:.2f} %")
        print("  ".join(line))
    print(f"largest |B/A - 1|: {100 * worst:.2f} %")


def main():
    args = [x for x in sys.argv[1:] if x != "--seed-mean"]
    if len(args) != 3:
        sys.exit(__doc__)
    a, b, path = args
    if "--seed-mean" in sys.argv:
        return main_seed_mean(a, b, path)
    worst = 0.0
    for name in sorted(os.listdir(b)):
        if not is_run(name, path):
            continue
        if not os.path.exists(os.path.join(a, name)):
            continue
        line = [name[len("moduli-") : -len(".csv")]]
        for col in ("eta_v_pa_s", "eta_s_pa_s"):
            ca, cb = curve(os.path.join(a, name), col), curve(os.path.join(b, name), col)
            if len(ca) < 2 or len(cb) < 2:
                line.append(f"{col}: no common samples")
                continue
            lo, hi = max(ca[0][0], cb[0][0]), min(ca[-1][0], cb[-1][0])
            if hi <= lo:
                line.append(f"{col}: no common density range")
                continue
            d = [abs(at(cb, x) / at(ca, x) - 1) for x in (lo + (hi - lo) * (k + 0.5) / 10 for k in range(10))]
            d.sort()
            med = 0.5 * (d[4] + d[5])
            worst = max(worst, d[-1])
            line.append(f"{col}: rho {lo:.4f}..{hi:.4f}, |B/A - 1| median {100 * med:.2f} %, max {100 * d[-1]:.2f} %")
        print("  ".join(line))
    print(f"largest |B/A - 1|: {100 * worst:.2f} %")


main()
