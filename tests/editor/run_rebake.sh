#!/bin/sh
# run_rebake.sh CUMULUS SRCDIR WORKDIR — scale (S) and rotate (R) gestures: preview bakes while
# the gesture runs, a full-resolution bake after each release (the editor reports each with
# --bench); the saved scene has the rotation and the scale.
set -e
exe=$1; src=$2; work=$3
mkdir -p "$work"; cd "$work"; rm -f scene.json out.json edit_scale_preview.png
cp "$src/tests/editor/scene.json" scene.json
"$exe" edit scene.json --script "$src/tests/editor/scale_rebake.json" --screenshot edit_rebake.png \
    --save-to out.json --bench 2> log.txt || { cat log.txt; exit 1; }
cat log.txt
test "$(grep -c 'release -> whole ring full-res #' log.txt)" -eq 2
test "$(grep -c 'release -> every drawn view full-res #' log.txt)" -eq 2
test -s edit_scale_preview.png
python3 - <<'PY'
import json, math
c = json.load(open("out.json"))["clouds"][0]
r = c["ellipsoids"][0]["radii"]
f = math.exp(80 * 0.005)   # 80 px of mouse x at 0.005 per px (controller.c)
ok = abs(c["yaw"] - 30) < 1e-9 and all(abs(r[i] - [400, 250, 300][i] * f) < 1e-6 for i in range(3)) \
     and c["position"] == [0, 1500, 0]
print("run_rebake: yaw %s radii %s position %s" % (c["yaw"], r, c["position"]))
raise SystemExit(0 if ok else 1)
PY
