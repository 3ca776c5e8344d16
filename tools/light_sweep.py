#!/usr/bin/env python3
"""light_sweep.py — the light-model sweep of docs/light.md §10, by `cumulus report --light-sweep`.

The sweep itself (the cases, the views, the models, the metrics, the Pareto front, the targets) is
C code: systems/report/report_light.c, documented in docs/accuracy.md "Light models". This script
only keeps the command lines of docs/light.md §10 and the checks of ctest test_light_sweep_quick:
it runs `cumulus report --light-sweep` with the flags below, prints its light_sweep.md and checks
its light_sweep.json.

usage: tools/light_sweep.py CUMULUS [--quick | --heavy] [--beta5] [--models a,b,..] [--out DIR] [--csv FILE]
                           [--check MODEL=BOUND[,MODEL=BOUND..]] [--beats A,B] [--views LIST]
                           [--worst MODEL:VIEWS=BOUND] [--spp N] [--ref-cache DIR]
  --quick: the castle and the thick cloud, CS 0.85, 64x48 px, reference 32 spp (about 5 s)
           (`cumulus report --light-sweep --cases castle-cs,thick-cs --resolution 64 --spp 32 --bake-resolution 64`)
  default: all clouds and phase functions, 96x72 px, 64 spp (`cumulus report --light-sweep`);
  --heavy: 160x120 px, 256 spp
  --beta5: only the stiff case, the castle at beta = 5/m with CS 0.85 (--cases castle5-cs)
  --models: passed on (default paper,flux,views); --out: the report's folder (default ./light_sweep);
  --csv: a copy of its light_sweep.csv
  --check: exit 1 unless each MODEL's mean |log| is at most BOUND; --beats: unless A's mean |log|
  and mean net block RMSE are both below B's (ctest test_light_sweep_quick)
  --views: passed on (default: all eight); --worst: exit 1 unless MODEL's |log| is at most BOUND in
  every view of VIEWS (a '+' list, e.g. views:90+180=0.2; ctest test_light_thick_quick)
  --spp: the references' samples per pixel (after the mode's); --ref-cache: passed on (references
  kept between runs). The thick case's check at full size (docs/light.md §10 session 8):
  light_sweep.py CUMULUS --beta5 --models views --spp 256 --worst views:0+30+60+90+120+150+180+below=0.223
"""
import json
import os
import shutil
import subprocess
import sys


def main():
    argv = sys.argv[1:]
    if not argv:
        print(__doc__)
        return 2
    exe = os.path.abspath(argv[0])
    mode, models, out, csv, beta5 = "default", "paper,flux,views", "light_sweep", None, False
    checks, beats, views, worst, spp, refcache = {}, None, None, [], None, None
    i = 1
    while i < len(argv):
        a = argv[i]
        if a in ("--quick", "--heavy"):
            mode = a[2:]
        elif a == "--beta5":
            beta5 = True
        elif a in ("--check", "--beats", "--models", "--out", "--csv", "--views", "--worst", "--spp", "--ref-cache"):
            if i + 1 >= len(argv):
                print("light_sweep.py: %s: missing value" % a, file=sys.stderr)
                return 2
            i += 1
            v = argv[i]
            if a == "--check":
                try:
                    for kv in v.split(","):
                        k, b = kv.split("=")
                        checks[k] = float(b)
                except ValueError:
                    print("light_sweep.py: --check %s: MODEL=BOUND[,MODEL=BOUND..]" % v, file=sys.stderr)
                    return 2
            elif a == "--beats":
                beats = v.split(",")
                if len(beats) != 2:
                    print("light_sweep.py: --beats %s: A,B" % v, file=sys.stderr)
                    return 2
            elif a == "--models":
                models = v
            elif a == "--views":
                views = v
            elif a == "--worst":
                try:
                    mv, b = v.split("=")
                    m, vl = mv.split(":")
                    worst.append((m, vl.split("+"), float(b)))
                except ValueError:
                    print("light_sweep.py: --worst %s: MODEL:VIEW+VIEW..=BOUND" % v, file=sys.stderr)
                    return 2
            elif a == "--out":
                out = v
            elif a == "--spp":
                if not v.isdigit() or int(v) < 1:
                    print("light_sweep.py: --spp %s: a positive integer" % v, file=sys.stderr)
                    return 2
                spp = v
            elif a == "--ref-cache":
                refcache = v
            else:
                csv = v
        else:
            print("light_sweep.py: %s: unknown flag" % a, file=sys.stderr)
            return 2
        i += 1
    for m in list(checks) + (beats or []) + [w[0] for w in worst]:
        if m not in models.split(","):
            print("light_sweep.py: model %s: not in --models" % m, file=sys.stderr)
            return 2
    cmd = [exe, "report", "--light-sweep", "--out", out, "--models", models, "--threads", "2"]
    cmd += {"quick": ["--resolution", "64", "--spp", "32", "--bake-resolution", "64"],
            "default": [], "heavy": ["--resolution", "160", "--spp", "256"]}[mode]
    if spp:
        cmd += ["--spp", spp]
    if refcache:
        cmd += ["--ref-cache", refcache]
    if views:
        cmd += ["--views", views]
    if beta5:
        cmd += ["--cases", "castle5-cs"]
    elif mode == "quick":
        cmd += ["--cases", "castle-cs,thick-cs"]
    rc = subprocess.call(["nice", "-n", "10"] + cmd)
    if rc:
        return rc
    with open(os.path.join(out, "light_sweep.md")) as f:
        print(f.read())
    if csv:
        shutil.copyfile(os.path.join(out, "light_sweep.csv"), csv)
    with open(os.path.join(out, "light_sweep.json")) as f:
        by = {m["model"]: m for m in json.load(f)["models"]}
    fails = 0
    for m, bound in checks.items():
        ok = by[m]["mean_abslog"] <= bound
        fails += not ok
        print("check: %s mean |log| %.3f %s %.3f" % (m, by[m]["mean_abslog"], "<=" if ok else "> (FAILED)", bound))
    if beats:
        a, b = by[beats[0]], by[beats[1]]
        ok = a["mean_abslog"] < b["mean_abslog"] and a["mean_net_rmse"] < b["mean_net_rmse"]
        fails += not ok
        print("check: %s (|log| %.3f, net RMSE %.3f) %s %s (%.3f, %.3f)" %
              (beats[0], a["mean_abslog"], a["mean_net_rmse"], "beats" if ok else "does not beat (FAILED)", beats[1],
               b["mean_abslog"], b["mean_net_rmse"]))
    rows = json.load(open(os.path.join(out, "light_sweep.json")))["rows"] if worst else []
    for m, vl, bound in worst:
        for v in vl:
            got = [r for r in rows if r["model"] == m and r["view"] == v]
            ok = len(got) > 0 and all(r["abslog"] <= bound for r in got)
            fails += not ok
            print("check: %s view %s |log| %s %s %.3f" % (m, v, ", ".join("%.3f" % r["abslog"] for r in got) or "none",
                                                       "<=" if ok else "> (FAILED)", bound))
    return 1 if fails else 0


if __name__ == "__main__":
    sys.exit(main())
