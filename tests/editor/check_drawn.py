#!/usr/bin/env python3
"""check_drawn.py SAVED BEFORE AFTER W H NAME... — every named cloud of SAVED is drawn in AFTER.

The cloud's centre is projected with the scene camera (look-at, world up +y, vertical fov, aspect
W/H, as check_drag.py); the median of a 21x21 box there (the median skips the selection outline's
thin lines) must differ by more than 12 grey levels from the same box in BEFORE, a screenshot of
the same view taken before the cloud existed or moved there: an empty outline (the copy not drawn,
the background showing) fails. PNG read with zlib only (8-bit RGB/RGBA, as the editor writes)."""
import json, math, struct, sys, zlib

def load(path):
    d = open(path, "rb").read(); pos = 8; idat = b""
    while pos < len(d):
        n, = struct.unpack(">I", d[pos:pos + 4]); t = d[pos + 4:pos + 8]; c = d[pos + 8:pos + 8 + n]; pos += 12 + n
        if t == b"IHDR": w, h, bd, ct = struct.unpack(">IIBB", c[:10])
        elif t == b"IDAT": idat += c
    if bd != 8 or ct not in (2, 6): sys.exit("check_drawn: %s: not 8-bit RGB(A)" % path)
    raw = zlib.decompress(idat); bpp = 3 if ct == 2 else 4; st = w * bpp; rows = []; prev = bytearray(st); i = 0
    for _ in range(h):
        f = raw[i]; i += 1; line = bytearray(raw[i:i + st]); i += st
        for x in range(st):
            a = line[x - bpp] if x >= bpp else 0; b = prev[x]; c = prev[x - bpp] if x >= bpp else 0
            if f == 1: line[x] = (line[x] + a) & 255
            elif f == 2: line[x] = (line[x] + b) & 255
            elif f == 3: line[x] = (line[x] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c; pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[x] = (line[x] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        rows.append(bytes(line)); prev = line
    return w, h, bpp, rows

def median_box(img, cx, cy, r=10):
    w, h, bpp, rows = img; v = []
    for y in range(max(0, cy - r), min(h, cy + r + 1)):
        for x in range(max(0, cx - r), min(w, cx + r + 1)):
            o = x * bpp; v.append(sum(rows[y][o:o + 3]) / 3.0)
    v.sort(); return v[len(v) // 2]

def norm(v):
    l = math.sqrt(sum(c * c for c in v)); return [c / l for c in v]
def cross(a, b):
    return [a[1]*b[2]-a[2]*b[1], a[2]*b[0]-a[0]*b[2], a[0]*b[1]-a[1]*b[0]]

saved = json.load(open(sys.argv[1])); before = load(sys.argv[2]); after = load(sys.argv[3])
W, H = float(sys.argv[4]), float(sys.argv[5])
cam = saved["camera"]; eye = cam["eye"]; look = cam["look"]; fov = cam.get("fov", 60)
f = norm([look[i] - eye[i] for i in range(3)]); r = norm(cross(f, [0, 1, 0])); u = cross(r, f)
th = math.tan(math.radians(fov) / 2)
bad = 0
for name in sys.argv[6:]:
    c = [c for c in saved["clouds"] if c["name"] == name]
    if not c: sys.exit("check_drawn: no cloud %s in %s" % (name, sys.argv[1]))
    d = [c[0]["position"][i] - eye[i] for i in range(3)]
    z = sum(d[i] * f[i] for i in range(3))
    x = (sum(d[i] * r[i] for i in range(3)) / z / th / (W / H) + 1) * W / 2
    y = (1 - sum(d[i] * u[i] for i in range(3)) / z / th) * H / 2
    mb, ma = median_box(before, int(x), int(y)), median_box(after, int(x), int(y))
    ok = abs(ma - mb) > 12
    print("check_drawn: %s at pixel (%.0f, %.0f): median grey %.1f before, %.1f after: %s" %
          (name, x, y, mb, ma, "drawn" if ok else "NOT DRAWN"))
    bad += not ok
sys.exit(1 if bad else 0)
