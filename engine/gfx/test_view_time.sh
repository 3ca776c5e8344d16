#!/bin/sh
# test_view_time.sh CUMULUS SCENE — run inside xvfb-run: `cumulus view --time 9` opens its window;
# ] four times and [ once (sent with xdotool) move the time of day by +4 × 15 − 15 min, so the
# title (refreshed twice a second) must say "time 09:45"; Shift+] then adds an hour (10:45); ESC quits.
"$1" view "$2" --size 160x90 --time 9 --latitude 45 --day 172 &
pid=$!
w=$(timeout 30 xdotool search --sync --name "cumulus view" | head -1)
[ -n "$w" ] || { echo "no window titled 'cumulus view' appeared"; kill $pid; exit 1; }
sleep 1
wait_title() {
  i=0
  while :; do
    t=$(xdotool getwindowname "$w")
    case "$t" in *"time $1 "*) echo "title: $t"; return 0 ;; esac
    i=$((i + 1))
    [ $i -gt 50 ] && { echo "title never said 'time $1': $t"; kill $pid; exit 1; }
    sleep 0.2
  done
}
wait_title 09:00
for k in bracketright bracketright bracketright bracketright bracketleft; do
  xdotool key --window "$w" $k
  sleep 0.1
done
wait_title 09:45
xdotool key --window "$w" shift+bracketright
wait_title 10:45
xdotool key --window "$w" Escape
i=0
while kill -0 $pid 2>/dev/null; do
  i=$((i + 1))
  [ $i -gt 100 ] && { echo "view still running 10 s after ESC"; kill $pid; exit 1; }
  sleep 0.1
done
wait $pid
