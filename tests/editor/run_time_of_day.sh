#!/bin/sh
# run_time_of_day.sh CUMULUS SRCDIR WORKDIR — the time of day in the editor window (docs/time_of_day.md):
# ] ×4, Shift+] and [ move it by +1 h 45 min from where it starts (the minute whose sun is nearest the
# file's direction, at 45 N on day 172); Ctrl+S saves it as sun.time, and the saved direction is the
# time's (the file loads back to the same bytes).
set -e
exe=$1; src=$2; work=$3
mkdir -p "$work"; cd "$work"; rm -f scene.json again.json edit_time.png
cp "$src/tests/editor/scene.json" scene.json
"$exe" edit scene.json --script "$src/tests/editor/time_of_day.json" --screenshot edit_time.png 2> log.txt || { cat log.txt; exit 1; }
test -s edit_time.png
"$exe" scene format scene.json --out again.json
cmp scene.json again.json
python3 - "$src/tests/editor/scene.json" <<'PY'
import json, math, sys
old = json.load(open(sys.argv[1]))["sun"]
new = json.load(open("scene.json"))["sun"]
t = new.get("time")
ok = t is not None and t["latitude"] == 45 and t["day"] == 172 and 0 <= t["hours"] < 24
m = round(t["hours"] * 60) if ok else -1
ok = ok and abs(t["hours"] * 60 - m) < 1e-6          # minutes: the start is to the minute, steps are 15/60 min
d = new["direction"]
ok = ok and abs(math.sqrt(sum(x * x for x in d)) - 1) < 1e-12
# the sun moved: 1 h 45 min from the start is 26° of hour angle
dot = sum(a * b for a, b in zip(d, old["direction"])) / math.sqrt(sum(x * x for x in old["direction"]))
ok = ok and dot < math.cos(math.radians(8))
print("time", t, "direction", d, "cos to the old sun %.4f" % dot)
sys.exit(0 if ok else 1)
PY
