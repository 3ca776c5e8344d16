#!/bin/sh
# xdotool_drag.sh CUMULUS SRCDIR WORKDIR — drives `cumulus edit` with real X events (xdotool)
# instead of a script: click the cloud at the window centre, drag it 120 px right and 30 px down
# through the X server, type 0.05 into the panel's extinction field, Ctrl+S, Esc. The saved scene
# must have the cloud where check_drag.py says and the typed extinction.
# Run inside xvfb-run (needs a window manager-free X server: coordinates are window-relative).
set -e
exe=$1; src=$2; work=$3
mkdir -p "$work"; rm -f "$work/scene.json"
cp "$src/tests/editor/scene.json" "$work/scene.json"
"$exe" edit "$work/scene.json" --size 1280x720 > "$work/xdotool.log" 2>&1 &
pid=$!
cleanup() { kill "$pid" 2>/dev/null || true; }
trap cleanup EXIT
wid=$(timeout 60 xdotool search --sync --name "cumulus edit" | head -1)
test -n "$wid"
sleep 2   # first frames (terrain, first bakes)
xdotool mousemove --window "$wid" 640 360
sleep 0.5
xdotool mousedown 1
sleep 0.5
for s in 1 2 3 4 5 6; do
    xdotool mousemove --window "$wid" $((640 + 20 * s)) $((360 + 5 * s)); sleep 0.3
done
sleep 0.5
xdotool mouseup 1
sleep 0.5
# the panel's extinction value (row 5), typed through the X keyboard (GLFW's char callback)
xdotool mousemove --window "$wid" 60 104
sleep 0.3
xdotool click 1
sleep 0.5
xdotool type --delay 80 "0.05"
sleep 0.3
xdotool key --window "$wid" Return
sleep 0.5
xdotool key --window "$wid" ctrl+s
sleep 1
xdotool key --window "$wid" Escape
for i in $(seq 1 100); do kill -0 "$pid" 2>/dev/null || break; sleep 0.2; done
if kill -0 "$pid" 2>/dev/null; then echo "xdotool_drag: the editor did not quit on Esc"; cat "$work/xdotool.log"; exit 1; fi
trap - EXIT
wait "$pid"
cat "$work/xdotool.log"
python3 "$src/tests/editor/check_drag.py" "$src/tests/editor/scene.json" "$work/scene.json" 1280 720 640 360 760 390
python3 - "$work/scene.json" <<'PY'
import json, sys
e = json.load(open(sys.argv[1]))["clouds"][0]["extinction"]
print("xdotool_drag: typed extinction saved as %s" % e)
raise SystemExit(0 if e == 0.05 else 1)
PY
