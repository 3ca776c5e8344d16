# cumulus_shapes.py — how the default scene's clouds got their shapes (session 2).
#
#     python3 tools/cumulus_shapes.py IN.json OUT.json && cumulus scene format OUT.json > SCENE.json
#
# For every cloud of IN it keeps the name, position, yaw and extinction and the box its ellipsoids
# spanned, and replaces the ellipsoids by a cumulus built in that box: a flat base of three wide,
# low ellipsoids, a body of six bulbs stacked in three narrowing levels (3, 2, 1), and three small
# "cauliflower" bulbs on the upper halves of the body bulbs; nothing hangs below the base. Twelve
# ellipsoids a cloud: the default scene's contract allows 4–12.
# Seeded per cloud (1000 + index), so the same IN gives the same OUT. A designer's starting point,
# not part of the build: the editor edits the result like any other scene.
import json, random, math, sys
src = sys.argv[1]; dst = sys.argv[2]
d = json.load(open(src))
def r3(x): return round(x, 1)
for ci, c in enumerate(d['clouds']):
    e = c['ellipsoids']
    x0 = min(q['center'][0]-q['radii'][0] for q in e); x1 = max(q['center'][0]+q['radii'][0] for q in e)
    y0 = min(q['center'][1]-q['radii'][1] for q in e); y1 = max(q['center'][1]+q['radii'][1] for q in e)
    z0 = min(q['center'][2]-q['radii'][2] for q in e); z1 = max(q['center'][2]+q['radii'][2] for q in e)
    W, H, D = (x1-x0), (y1-y0), (z1-z0)
    cx, cz = (x0+x1)/2, (z0+z1)/2
    base = y0 + 0.02*H
    rng = random.Random(1000 + ci)
    out = []
    def add(cxx, cyy, czz, rx, ry, rz, rc, rs):
        # keep the base flat: nothing hangs below it by more than a few metres
        if cyy - ry < base - 0.02*H:
            ry = max(cyy - base + 0.02*H, 0.05*H)
        out.append({"center": [r3(cxx-0), r3(cyy), r3(czz)], "radii": [r3(rx), r3(ry), r3(rz)],
                    "density_center": round(rc, 2), "density_surface": round(rs, 2)})
    # 1. a flat, wide base layer
    nb = 3
    for k in range(nb):
        a = 2*math.pi*k/nb + rng.uniform(-0.4, 0.4)
        px = cx + 0.18*W*math.cos(a); pz = cz + 0.18*D*math.sin(a)
        add(px, base + 0.16*H, pz, 0.24*W, 0.16*H, 0.24*D, 0.9, 0.35)
    # 2. the body: stacked bulbs narrowing upward, leaning toward one side
    lean = rng.uniform(-0.1, 0.1)
    big = []
    levels = 3
    for L in range(levels):
        f = 1.0 - 0.25*L
        n = 3 - L if L < 2 else 1
        for k in range(n):
            a = rng.uniform(0, 2*math.pi)
            rad = 0.18*W*f*rng.uniform(0.3, 1.0)
            px = cx + lean*W*L/levels + rad*math.cos(a)
            pz = cz + 0.18*D*f*rng.uniform(0.3, 1.0)*math.sin(a)
            r = (0.3 - 0.06*L)*min(W, D)*rng.uniform(0.85, 1.15)
            py = base + 0.25*H + L*0.22*H
            ry = min(r*0.95, 0.34*H)
            add(px, py, pz, r*rng.uniform(0.95, 1.15), ry, r*rng.uniform(0.95, 1.1), 1.0, 0.4)
            big.append(out[-1])
    # 3. cauliflower detail: small bulbs on the upper half of the body bulbs
    for k in range(3):
        b = rng.choice(big)
        (bx, by, bz), (rx, ry, rz) = b['center'], b['radii']
        th = rng.uniform(0, 2*math.pi); ph = rng.uniform(0.15, 1.25)  # from the top, not the bottom
        nx, ny, nz = math.sin(ph)*math.cos(th), math.cos(ph), math.sin(ph)*math.sin(th)
        s = rng.uniform(0.4, 0.6)
        r = s*min(rx, rz)
        px, py, pz = bx + nx*rx*0.95, by + ny*ry*0.95, bz + nz*rz*0.95
        if py + r*0.9 > base + H*1.02: continue
        add(px, py, pz, r, r*0.9, r, 1.0, 0.6)
    c['ellipsoids'] = out
json.dump(d, open(dst, 'w'), indent=1)
print([len(c['ellipsoids']) for c in d['clouds']])
