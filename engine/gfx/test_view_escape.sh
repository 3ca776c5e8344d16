#!/bin/sh
# test_view_escape.sh CUMULUS SCENE — run inside xvfb-run: `cumulus view` opens its window, ESC
# (sent to the window with xdotool) must make it exit 0 within a few seconds.
"$1" view "$2" --size 160x90 &
pid=$!
w=$(timeout 30 xdotool search --sync --name "cumulus view" | head -1)
[ -n "$w" ] || { echo "no window titled 'cumulus view' appeared"; kill $pid; exit 1; }
sleep 1
xdotool key --window "$w" Escape
i=0
while kill -0 $pid 2>/dev/null; do
  i=$((i + 1))
  [ $i -gt 100 ] && { echo "view still running 10 s after ESC"; kill $pid; exit 1; }
  sleep 0.1
done
wait $pid
rc=$?
echo "view exited with $rc after ESC"
exit $rc
