# view_window.sh — sourced by the `cumulus view` window tests (test_view_escape.sh, test_view_time.sh),
# run inside xvfb-run. open_view CUMULUS ARGS... starts `cumulus view ARGS...` in the background and
# sets $pid and $w (its window, titled "cumulus view"); quit_view sends ESC and exits with the
# view's status, failing if it is still running 10 s later.
open_view() {
  cumulus=$1
  shift
  "$cumulus" view "$@" &
  pid=$!
  w=$(timeout 30 xdotool search --sync --name "cumulus view" | head -1)
  [ -n "$w" ] || { echo "no window titled 'cumulus view' appeared"; kill $pid; exit 1; }
  sleep 1
}

quit_view() {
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
}
