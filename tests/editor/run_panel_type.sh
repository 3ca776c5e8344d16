#!/bin/sh
# run_panel_type.sh CUMULUS SRCDIR WORKDIR — typing values into the panel in a window (docs/editor.md):
# select the cloud, click the extinction value, type 0.02, Enter; the window is 480 px high so
# the ellipsoid rows are below the fold: the wheel over the panel scrolls to them; radii.y = 0 is
# refused (the status line says why, Esc cancels: the editor stays open); ellipsoid 0's centre.y
# typed as 120; undo, redo, Ctrl+S. The saved scene has both values and nothing else changed.
set -e
exe=$1; src=$2; work=$3
mkdir -p "$work"; cd "$work"; rm -f scene.json panel_typing.png panel_refused.png log.txt
cp "$src/tests/editor/scene.json" scene.json
"$exe" edit scene.json --size 1280x480 --script "$src/tests/editor/panel_type.json" --screenshot panel_end.png \
    > log.txt 2>&1 || { cat log.txt; exit 1; }
cat log.txt
test -s panel_typing.png && test -s panel_refused.png
grep -q "EDIT: .* frames, 2 commands, saved" log.txt
python3 - "$src/tests/editor/scene.json" <<'PY'
import json, sys
a = json.load(open(sys.argv[1])); b = json.load(open("scene.json"))
ca, cb = a["clouds"][0], b["clouds"][0]
print("run_panel_type: extinction %s, ellipsoid 0 centre %s radii %s" % (cb["extinction"], cb["ellipsoids"][0]["center"],
      cb["ellipsoids"][0]["radii"]))
ok = cb["extinction"] == 0.02 and cb["ellipsoids"][0]["center"] == [0, 120, 0]
ca["extinction"] = 0.02; ca["ellipsoids"][0]["center"] = [0, 120, 0]
ok = ok and ca == cb and {k: v for k, v in a.items() if k != "clouds"} == {k: v for k, v in b.items() if k != "clouds"}
raise SystemExit(0 if ok else 1)
PY
