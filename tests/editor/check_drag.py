#!/usr/bin/env python3
"""check_drag.py SCENE_IN SAVED W H X0 Y0 X1 Y1 — the editor test's independent check (docs/editor.md).

Recomputes where a ground-plane drag from pixel (X0, Y0) to (X1, Y1) must put the first cloud:
the view ray of the scene camera (look-at, world up +y, vertical fov, aspect W/H) hits the
cloud's ellipsoids at the grab point; the cloud moves by the horizontal offset between the grab
point and where the ray through (X1, Y1) crosses the horizontal plane through the grab point.
Exits 1 with the numbers when SAVED's first cloud is not there (1e-6 m), or not dirty-saved."""
import json, math, sys

def norm(v):
    l = math.sqrt(sum(c * c for c in v)); return [c / l for c in v]
def cross(a, b):
    return [a[1]*b[2]-a[2]*b[1], a[2]*b[0]-a[0]*b[2], a[0]*b[1]-a[1]*b[0]]

scene = json.load(open(sys.argv[1])); saved = json.load(open(sys.argv[2]))
W, H, x0, y0, x1, y1 = map(float, sys.argv[3:9])
cam = scene["camera"]; eye = cam["eye"]; look = cam["look"]; fov = cam.get("fov", 60)
f = norm([look[i] - eye[i] for i in range(3)]); r = norm(cross(f, [0, 1, 0])); u = cross(r, f)
th = math.tan(math.radians(fov) / 2)
def ray(x, y):
    nx = (2 * x / W - 1) * th * W / H; ny = (1 - 2 * y / H) * th
    return norm([f[i] + nx * r[i] + ny * u[i] for i in range(3)])
c = scene["clouds"][0]; p = c["position"]; yaw = math.radians(c.get("yaw", 0))
def to_obj(v):
    return [v[0] * math.cos(yaw) + v[2] * math.sin(yaw), v[1], -v[0] * math.sin(yaw) + v[2] * math.cos(yaw)]
d0 = ray(x0, y0); best = None
for e in c["ellipsoids"]:
    o = to_obj([eye[i] - p[i] for i in range(3)]); d = to_obj(d0)
    P = [(o[i] - e["center"][i]) / e["radii"][i] for i in range(3)]; Q = [d[i] / e["radii"][i] for i in range(3)]
    A = sum(q * q for q in Q); B = 2 * sum(P[i] * Q[i] for i in range(3)); C = sum(q * q for q in P) - 1
    disc = B * B - 4 * A * C
    if disc < 0: continue
    t = (-B - math.sqrt(disc)) / (2 * A)
    if t > 0 and (best is None or t < best): best = t
if best is None: sys.exit("check_drag: the press pixel misses the cloud")
grab = [eye[i] + best * d0[i] for i in range(3)]
d1 = ray(x1, y1); t1 = (grab[1] - eye[1]) / d1[1]; hit = [eye[i] + t1 * d1[i] for i in range(3)]
want = [p[0] + hit[0] - grab[0], p[1], p[2] + hit[2] - grab[2]]
got = saved["clouds"][0]["position"]
err = max(abs(want[i] - got[i]) for i in range(3))
print("check_drag: expected %s, saved %s, |diff| %.3g m" % (["%.6f" % v for v in want], got, err))
moved = math.hypot(want[0] - p[0], want[2] - p[2])
sys.exit(0 if err < 1e-6 and moved > 1 else 1)
