#!/bin/sh
# test_view_time.sh CUMULUS SCENE — run inside xvfb-run: `cumulus view --time 9` opens its window;
# ] four times and [ once (sent with xdotool) move the time of day by +4 × 15 − 15 min, so the
# title (refreshed twice a second) must say "time 09:45"; Shift+] then adds an hour (10:45); ESC quits.
. "$(dirname "$0")/view_window.sh"
open_view "$1" "$2" --size 160x90 --time 9 --latitude 45 --day 172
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
quit_view
