#!/bin/sh
# run_script.sh CUMULUS SRCDIR WORKDIR — scripted select → drag → undo → redo → Ctrl+S under the
# display xvfb-run gave us; the saved scene must have the cloud where check_drag.py computes.
set -e
exe=$1; src=$2; work=$3
mkdir -p "$work"; rm -f "$work/scene.json" "$work/edit_script.png"
cp "$src/tests/editor/scene.json" "$work/scene.json"
"$exe" edit "$work/scene.json" --script "$src/tests/editor/select_drag_undo_redo.json" \
    --screenshot "$work/edit_script.png" --bench
test -s "$work/edit_script.png"
python3 "$src/tests/editor/check_drag.py" "$src/tests/editor/scene.json" "$work/scene.json" 1280 720 640 360 760 390
