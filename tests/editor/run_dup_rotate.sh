#!/bin/sh
# run_dup_rotate.sh CUMULUS SRCDIR WORKDIR — select "a", Ctrl+D (copy "a_1" added in place by
# cu_clouds_source_reload), R 30° (cu_clouds_edit of the copy), Ctrl+S; the copy must be drawn in
# dup_rotated.png where the saved scene puts it (check_drawn.py against the screenshot taken
# before the duplicate), not an empty selection outline.
set -e
exe=$1; src=$2; work=$3
mkdir -p "$work"; rm -f "$work/scene.json" "$work/dup_before.png" "$work/dup_rotated.png"
cp "$src/tests/editor/scene.json" "$work/scene.json"
cd "$work"
"$exe" edit scene.json --script "$src/tests/editor/dup_rotate_check.json"
test -s dup_before.png && test -s dup_rotated.png
python3 "$src/tests/editor/check_drawn.py" scene.json dup_before.png dup_rotated.png 1280 720 a_1
