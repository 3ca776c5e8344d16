#!/bin/sh
# run_reload.sh CUMULUS SRCDIR WORKDIR — in-window hot reload (docs/editor.md). The editor opens a
# two-cloud scene and drags cloud "a" (unsaved); then this script rewrites the scene file from
# outside, atomically (temporary file + rename), changing only cloud "b". The editor must reload
# it, take b from the file, keep its own unsaved move of a and that move's undo entry: the
# script then undoes the move (a back where it was), saves with Ctrl+S (the file: a as at the
# start, b as rewritten), redoes it and saves again at the end (--save-to: a where the drag put
# it, check_drag.py, and b as rewritten).
set -e
exe=$1; src=$2; work=$3
mkdir -p "$work"; cd "$work"; rm -f scene.json scene_in.json out.json edited.png reloaded.png log.txt
python3 - "$src/tests/editor/scene.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
# b differs from a in shape: two identical clouds share one baked set in the runtime (its plan),
# and an edit of one of them then never completes there (reported to systems/billboard)
b = json.loads(json.dumps(s["clouds"][0])); b["name"] = "b"; b["position"] = [3000, 1500, -3000]
b["ellipsoids"][0]["radii"] = [350, 220, 280]
s["clouds"].append(b)
json.dump(s, open("scene_in.json", "w"), indent=1)
PY
cp scene_in.json scene.json
"$exe" edit scene.json --script "$src/tests/editor/reload.json" --save-to out.json --bench > log.txt 2>&1 &
pid=$!
cleanup() { kill "$pid" 2>/dev/null || true; }
trap cleanup EXIT
for i in $(seq 1 600); do test -s edited.png && break; kill -0 "$pid" 2>/dev/null || break; sleep 0.2; done
test -s edited.png || { echo "run_reload: the editor never got to the edit"; cat log.txt; exit 1; }
python3 - <<'PY'
import json, os
s = json.load(open("scene.json"))
b = [c for c in s["clouds"] if c["name"] == "b"][0]
b["position"] = [3400, 1600, -3000]; b["extinction"] = 0.02
json.dump(s, open("scene.json.tmp", "w"), indent=1)
os.replace("scene.json.tmp", "scene.json")
PY
st=0; wait "$pid" || st=$?
trap - EXIT
cat log.txt
test "$st" -eq 0
grep -q "reloaded .*: 1 cloud(s) changed on disk, 0 history entries dropped, 1 kept" log.txt
test -s reloaded.png
python3 - <<'PY'
import json
def clouds(p): return {c["name"]: c for c in json.load(open(p))["clouds"]}
orig, mid, end = clouds("scene_in.json"), clouds("scene.json"), clouds("out.json")
ok = True
for name, cs in (("Ctrl+S after undo", mid), ("--save-to after redo", end)):
    b = cs["b"]
    good_b = b["position"] == [3400, 1600, -3000] and b["extinction"] == 0.02
    print("run_reload: %s: a at %s, b at %s extinction %s" % (name, cs["a"]["position"], b["position"], b["extinction"]))
    ok = ok and good_b
ok = ok and mid["a"]["position"] == orig["a"]["position"] and end["a"]["position"] != orig["a"]["position"]
raise SystemExit(0 if ok else 1)
PY
python3 "$src/tests/editor/check_drag.py" scene_in.json out.json 1280 720 640 360 760 390
