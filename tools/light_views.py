#!/usr/bin/env python3
"""light_views.py — the bake's light model against the reference path tracer on four views of the
default scene's `castle` cloud (docs/light.md §9): from the sun's side, 90° from it, against it
(toward the sun) and from below. Each view is rendered by `cumulus render --mode reference` (256
samples per pixel) and `--mode volume` (the bake's own light field and ray caster) at 160x90, as
float PFMs of the clouds alone; the figure is the ratio of the mean radiance (green) over the pixels
the reference covers (alpha > 0.5).

usage: tools/light_views.py CUMULUS SCENE [--volume-flag ...]   (run from a scratch folder)
"""
import os
import struct
import subprocess
import sys

CENTRE = "-1400,1665,-300"
EYES = {"sun": "-4070,1300,-780", "side": "-870,1300,-3250", "anti": "1270,1300,180", "below": "-1400,500,-250"}


def read_pfm(path):
    with open(path, "rb") as f:
        kind = f.readline().strip()
        w, h = map(int, f.readline().split())
        scale = float(f.readline())
        n = 3 if kind == b"PF" else 1
        data = f.read(w * h * n * 4)
    return n, struct.unpack(("<" if scale < 0 else ">") + "%df" % (w * h * n), data)


def render(exe, scene, mode, eye, prefix, extra):
    cmd = [exe, "render", scene, "--mode", mode, "--eye", eye, "--look", CENTRE, "--fov", "40", "--size", "160x90",
           "--out", prefix + ".png", "--float", prefix] + extra
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def main():
    exe, scene, extra = sys.argv[1], sys.argv[2], sys.argv[3:]
    tag = os.path.splitext(os.path.basename(scene))[0]
    logs = []
    for name, eye in EYES.items():
        ref = "ref_%s_%s" % (tag, name)
        if not os.path.exists(ref + ".pfm"):
            render(exe, scene, "reference", eye, ref, ["--spp", "256", "--seed", "1"])
        vol = "vol_%s_%s" % (tag, name)
        render(exe, scene, "volume", eye, vol, extra)
        n, r = read_pfm(ref + ".pfm")
        _, a = read_pfm(ref + "_alpha.pfm")
        _, v = read_pfm(vol + ".pfm")
        mask = [i for i, x in enumerate(a) if x > 0.5]
        mr = sum(r[n * i + 1] for i in mask) / max(len(mask), 1)
        mv = sum(v[n * i + 1] for i in mask) / max(len(mask), 1)
        logs.append(abs(__import__("math").log(mv / mr)))
        print("%-6s reference %.4f  bake %.4f  ratio %.3f  (%d px)" % (name, mr, mv, mv / mr, len(mask)))
    print("mean |log(bake/reference)| %.3f" % (sum(logs) / len(logs)))


if __name__ == "__main__":
    main()
