#!/usr/bin/env python3
"""light_sweep.py — the light-model sweep of docs/light.md §10: each light model of the bake against
the reference path tracer, from eight directions around the sun, on several clouds and phase
functions; error against bake time, with the Pareto front.

Views (the angle between the eye's line of sight and the direction toward the sun): 0° (looking
toward the sun, the sun behind the cloud), 30°, 60°, 90°, 120°, 150°, 180° (the sun behind the
eye), and from straight below. Clouds: the default scene's `castle` (β 0.02/m), the SPEC's single
cloud (assets/scenes/single_cloud.json, β 0.01/m) and the same cloud three times thicker (β 0.03/m).
Phase functions: Cornette–Shanks 0.85, Henyey–Greenstein 0.85, isotropic. Models: `paper` (the
SPEC's: pattern, M 3, R 4, isotropic ms), `flux` (the default scene's before docs/light.md §10:
photons 10⁵, M 32, ms_voxels 32, the P1 flux term), `views` (the same photons with per-view
tallies, bake.ms_phase "views": the default scene's now), `deltam` (flux with bake.ms_peak
"delta-m"), `trunc10` … `trunc45` (flux with ms_peak "truncated" at that half-angle). The sun is
the default scene's (25° above the horizon); no ambient light (the sweep measures the sun's
multiple scattering).

Each view is rendered by `cumulus render --mode reference` (nice -n 10) and `--mode volume` (the
bake's light field and ray caster) as float PFMs of the clouds alone. Per view: the ratio of the
mean radiance (green) over the pixels the reference covers (alpha > 0.5), |log| of it, and the
relative RMSE of 4×4-pixel block means over the blocks the reference covers fully (normalised by
the reference's mean), also less the reference's own noise (its per-pixel standard error, summed
over the block: sqrt(RMSE² − noise²)). Bake time: the light's `prepare` seconds of the volume
render (--json; with `views` that is one tally, toward the camera, where a bake has 33).
Summary: per model the mean and worst |log| and block RMSE, how many views meet both targets of
docs/light.md §10 (|log| <= 0.08, net RMSE <= 0.15), the Pareto front of mean |log| against
prepare time; per view direction; per case.

usage: tools/light_sweep.py CUMULUS [--quick | --heavy] [--beta5] [--models a,b,..] [--out DIR] [--csv FILE]
                           [--check MODEL=BOUND[,MODEL=BOUND..]] [--beats A,B]
  --check: exit 1 unless each MODEL's mean |log| is at most BOUND; --beats: unless A's mean |log|
  and mean net block RMSE are both below B's (ctest test_light_sweep_quick)
  --beta5: only the stiff case, the castle at β = 5/m with CS 0.85 (the target there is ±25 %)
  --quick: castle and the thick cloud, CS 0.85, 64x48 px, reference 32 spp (a few minutes)
  default: all clouds and phase functions, 96x72 px, 64 spp;  --heavy: 160x120 px, 256 spp
Reference images are kept in --out (default ./light_sweep) and reused when present.
"""
import json
import math
import os
import struct
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SUN = (-0.8925349121858985, 0.4226165309689196, -0.1574061570622526)
ANGLES = [0, 30, 60, 90, 120, 150, 180]

MODELS = {
    "paper": {"orders": 3, "pattern_radius": 4},
    "flux": {"orders": 32, "pattern_radius": 16, "ms_phase": "flux", "ms_voxels": 32, "ms_photons": 100000},
    "deltam": {"orders": 32, "pattern_radius": 16, "ms_phase": "flux", "ms_voxels": 32, "ms_photons": 100000,
               "ms_peak": "delta-m"},
}
MODELS["views"] = dict(MODELS["flux"], ms_phase="views")
for _k in (2, 3, 4, 10):  # bias against noise (docs/light.md §10): the same tallies with 2, 3, 4 and 10 times the photons
    MODELS["views_x%d" % _k] = dict(MODELS["views"], ms_photons=_k * 100000)
for _a in (10, 20, 30, 45):  # the truncated peak of §10, by its half-angle
    MODELS["trunc%d" % _a] = dict(MODELS["flux"], ms_peak="truncated", ms_peak_angle=_a)
PHASES = {"cs": {"model": "cornette-shanks", "g": 0.85}, "hg": {"model": "henyey-greenstein", "g": 0.85},
          "iso": {"model": "isotropic", "g": 0.85}}


def clouds():
    with open(os.path.join(ROOT, "assets/scenes/default.json")) as f:
        castle = next(c for c in json.load(f)["clouds"] if c["name"] == "castle")
    with open(os.path.join(ROOT, "assets/scenes/single_cloud.json")) as f:
        single = json.load(f)["clouds"][0]
    thick = dict(single, name="thick", extinction=3 * single["extinction"])
    return {"castle": castle, "single": single, "thick": thick, "castle5": dict(castle, name="castle5", extinction=5.0)}


def read_pfm(path):
    with open(path, "rb") as f:
        kind = f.readline().strip()
        w, h = map(int, f.readline().split())
        scale = float(f.readline())
        n = 3 if kind == b"PF" else 1
        data = f.read(w * h * n * 4)
    v = struct.unpack(("<" if scale < 0 else ">") + "%df" % (w * h * n), data)
    return w, h, n, v


def norm(v):
    l = math.sqrt(sum(x * x for x in v))
    return tuple(x / l for x in v)


def eyes(centre, dist):
    """name -> eye position: the angle between the line of sight and the direction to the sun."""
    s = norm(SUN)
    e = norm((s[1] * 0 - s[2] * 1, s[2] * 0 - s[0] * 0, s[0] * 1 - s[1] * 0))  # s × up: horizontal, ⟂ s
    out = {}
    for a in ANGLES:
        t = math.radians(a)
        u = tuple(-math.cos(t) * s[k] + math.sin(t) * e[k] for k in range(3))  # from the cloud to the eye
        out["%d" % a] = tuple(centre[k] + dist * u[k] for k in range(3))
    out["below"] = (centre[0], centre[1] - dist, centre[2] + 0.05 * dist)
    return out


def scene(cloud, phase, model):
    bake = {"views": 32, "resolution": 256, "voxels": 100, "view_distance": 3000, "absorption": "upstream",
            "ray_step": 1, "phase": dict(phase, table_size=0)}
    bake.update(MODELS[model])
    c = dict(cloud, position=[0, 1500, 0])
    return {"version": 1, "sun": {"direction": list(SUN), "irradiance": [1, 1, 1]},
            "terrain": {"seed": 7, "size": 16000, "resolution": 65, "height": 100, "roughness": 0.5},
            "shadows": "physical", "bake": bake, "runtime": {"blend": "paper", "under": "paper"}, "clouds": [c],
            "camera": {"eye": [-3000, 1500, 0], "look": [0, 1500, 0], "fov": 40, "near": 1, "far": 100000}}


def metrics(ref, vol):
    w, h, n, r = read_pfm(ref + ".pfm")
    _, _, _, a = read_pfm(ref + "_alpha.pfm")
    _, _, _, v = read_pfm(vol + ".pfm")
    se_img = read_pfm(ref + "_stderr.pfm")[3] if os.path.exists(ref + "_stderr.pfm") else None
    mask = [i for i, x in enumerate(a) if x > 0.5]
    mr = sum(r[n * i + 1] for i in mask) / max(len(mask), 1)
    mv = sum(v[n * i + 1] for i in mask) / max(len(mask), 1)
    se, nb, fl = 0.0, 0, 0.0
    for by in range(0, h - 3, 4):
        for bx in range(0, w - 3, 4):
            px = [(by + j) * w + bx + i for j in range(4) for i in range(4)]
            if min(a[p] for p in px) <= 0.5:
                continue
            br = sum(r[n * p + 1] for p in px) / 16
            bv = sum(v[n * p + 1] for p in px) / 16
            se += (bv - br) ** 2
            nb += 1
            if se_img:  # the reference's own standard error of this block's mean
                ns = len(se_img) // (w * h)
                fl += sum(se_img[ns * p + (1 if ns == 3 else 0)] ** 2 for p in px) / 256.0
    rmse = math.sqrt(se / nb) / mr if nb and mr > 0 else float("nan")
    floor = math.sqrt(fl / nb) / mr if nb and mr > 0 and se_img else float("nan")
    return mr, mv, rmse, len(mask), floor


def net(r):
    """the block RMSE less the reference's own noise (independent of the bake's error)"""
    f = r["ref_noise"] if r["ref_noise"] == r["ref_noise"] else 0.0
    return math.sqrt(max(0.0, r["rmse"] ** 2 - f * f))


def run(cmd, nice=False):
    if nice:
        cmd = ["nice", "-n", "10"] + cmd
    p = subprocess.run(cmd, check=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return p.stdout


def pareto(points):
    """indices of the points no other point beats in both time and error"""
    keep = []
    for i, (t, e) in enumerate(points):
        if not any((t2 <= t and e2 <= e) and (t2 < t or e2 < e) for j, (t2, e2) in enumerate(points) if j != i):
            keep.append(i)
    return keep


def main():
    argv = sys.argv[1:]
    if not argv:
        print(__doc__)
        return 2
    exe = os.path.abspath(argv[0])
    mode, models, out, csv, beta5 = "default", ["paper", "flux", "views"], "light_sweep", None, False
    checks, beats = {}, None
    i = 1
    while i < len(argv):
        if argv[i] in ("--quick", "--heavy"):
            mode = argv[i][2:]
        elif argv[i] == "--check":
            i += 1
            try:
                for kv in argv[i].split(","):
                    k, v = kv.split("=")
                    checks[k] = float(v)
            except ValueError:
                print("light_sweep.py: --check %s: MODEL=BOUND[,MODEL=BOUND..]" % argv[i], file=sys.stderr)
                return 2
        elif argv[i] == "--beats":
            i += 1
            beats = argv[i].split(",")
            if len(beats) != 2:
                print("light_sweep.py: --beats %s: A,B" % argv[i], file=sys.stderr)
                return 2
        elif argv[i] == "--beta5":
            beta5 = True
        elif argv[i] == "--models":
            i += 1
            models = argv[i].split(",")
        elif argv[i] == "--out":
            i += 1
            out = argv[i]
        elif argv[i] == "--csv":
            i += 1
            csv = argv[i]
        else:
            print("light_sweep.py: %s: unknown flag" % argv[i], file=sys.stderr)
            return 2
        i += 1
    for m in models + list(checks) + (beats or []):
        if m not in MODELS or m not in models:
            print("light_sweep.py: model %s: unknown, or not in --models" % m, file=sys.stderr)
            return 2
    size, spp = {"quick": ("64x48", 32), "default": ("96x72", 64), "heavy": ("160x120", 256)}[mode]
    cl = clouds()
    cases = [(c, p) for c in ("castle", "single", "thick") for p in ("cs", "hg", "iso")]
    if mode == "quick":
        cases = [("castle", "cs"), ("thick", "cs")]
    if beta5:  # the stiff case: the castle at β = 5/m (optical diameter in the thousands), CS 0.85 only
        cases = [("castle5", "cs")]
    os.makedirs(out, exist_ok=True)
    rows = []
    centre = (0, 1500, 0)
    for cname, pname in cases:
        for model in models:
            path = os.path.join(out, "%s_%s_%s.json" % (cname, pname, model))
            with open(path, "w") as f:
                json.dump(scene(cl[cname], PHASES[pname], model), f)
        dist = 3000 if cname.startswith("castle") else 2500
        for vname, eye in eyes(centre, dist).items():
            common = ["--eye", "%.3f,%.3f,%.3f" % eye, "--look", "0,1500,0", "--fov", "40", "--size", size, "--threads", "2"]
            ref = os.path.join(out, "ref_%s_%s_%s_%s" % (cname, pname, vname, size))
            if not os.path.exists(ref + "_alpha.pfm"):
                run([exe, "render", os.path.join(out, "%s_%s_%s.json" % (cname, pname, models[0])), "--mode", "reference",
                     "--spp", str(spp), "--seed", "1", "--out", ref + ".png", "--float", ref] + common, nice=True)
            for model in models:
                vol = os.path.join(out, "vol_%s_%s_%s_%s" % (cname, pname, model, vname))
                t0 = time.time()
                js = run([exe, "render", os.path.join(out, "%s_%s_%s.json" % (cname, pname, model)), "--mode", "volume",
                          "--json", "--out", vol + ".png", "--float", vol] + common)
                wall = time.time() - t0
                prep = json.loads(js.strip().splitlines()[-1])["seconds"]["prepare"]
                mr, mv, rmse, npx, floor = metrics(ref, vol)
                ratio = mv / mr if mr > 0 else float("nan")
                rows.append({"cloud": cname, "phase": pname, "view": vname, "model": model, "ref": mr, "bake": mv,
                             "ratio": ratio, "abslog": abs(math.log(ratio)) if ratio > 0 else float("inf"),
                             "rmse": rmse, "ref_noise": floor, "prepare_s": prep, "wall_s": wall, "px": npx})
                r = rows[-1]
                print("%-6s %-3s %-5s %-6s ref %.5f bake %.5f ratio %.3f |log| %.3f block-rmse %.3f (reference noise %.3f) prepare %.2fs" %
                      (cname, pname, vname, model, mr, mv, ratio, r["abslog"], rmse, floor, prep), flush=True)
    if csv:
        with open(csv, "w") as f:
            keys = list(rows[0].keys())
            f.write(",".join(keys) + "\n")
            for r in rows:
                f.write(",".join(str(r[k]) for k in keys) + "\n")
    print("\nper model (all views and cases): mean |log|, max |log|, mean block RMSE, max block RMSE, the same "
          "less the reference's noise (mean, max), views within both targets (|log| <= 0.08, net RMSE <= 0.15), "
          "mean prepare s")
    summary = []
    for m in models:
        rs = [r for r in rows if r["model"] == m]
        ml = sum(r["abslog"] for r in rs) / len(rs)
        mx = max(r["abslog"] for r in rs)
        me = sum(r["rmse"] for r in rs) / len(rs)
        mxe = max(r["rmse"] for r in rs)
        ne = sum(net(r) for r in rs) / len(rs)
        nxe = max(net(r) for r in rs)
        ok = sum(1 for r in rs if r["abslog"] <= 0.08 and net(r) <= 0.15)
        tp = sum(r["prepare_s"] for r in rs) / len(rs)
        summary.append((m, ml, mx, me, mxe, ne, nxe, ok, len(rs), tp))
    fl = [r["ref_noise"] for r in rows if r["ref_noise"] == r["ref_noise"]]
    if fl:
        print("reference noise in the block RMSE (its standard error per block): mean %.3f, max %.3f" %
              (sum(fl) / len(fl), max(fl)))
    front = pareto([(s[9], s[1]) for s in summary])
    for k, s in enumerate(summary):
        print("%-7s %.3f %.3f %.3f %.3f %.3f %.3f %d/%d %.3f%s" % (s + (" (Pareto front)" if k in front else "",)))
    print("\nper model and view (mean over cases): ratio | block RMSE less the reference's noise")
    views = ["%d" % a for a in ANGLES] + ["below"]
    print("%-7s " % "" + " ".join("%13s" % v for v in views))
    for m in models:
        cells = []
        for v in views:
            rs = [r for r in rows if r["model"] == m and r["view"] == v]
            cells.append("%5.2f | %5.2f" % (sum(r["ratio"] for r in rs) / len(rs), sum(net(r) for r in rs) / len(rs)))
        print("%-7s " % m + " ".join("%13s" % c for c in cells))
    print("\nper case (cloud, phase): worst |log| and worst net block RMSE over the eight views, per model")
    for cname, pname in cases:
        print("%-6s %-3s " % (cname, pname) + "  ".join(
            "%s %.3f/%.3f" % (m, max(r["abslog"] for r in rows if r["model"] == m and r["cloud"] == cname and r["phase"] == pname),
                              max(net(r) for r in rows if r["model"] == m and r["cloud"] == cname and r["phase"] == pname))
            for m in models))
    fails = 0
    by = {s[0]: s for s in summary}
    for m, bound in checks.items():
        ok = by[m][1] <= bound
        fails += not ok
        print("check: %s mean |log| %.3f %s %.3f" % (m, by[m][1], "<=" if ok else "> (FAILED)", bound))
    if beats:
        a, b = by[beats[0]], by[beats[1]]
        ok = a[1] < b[1] and a[5] < b[5]
        fails += not ok
        print("check: %s (|log| %.3f, net RMSE %.3f) %s %s (%.3f, %.3f)" %
              (beats[0], a[1], a[5], "beats" if ok else "does not beat (FAILED)", beats[1], b[1], b[5]))
    return 1 if fails else 0


if __name__ == "__main__":
    sys.exit(main())
