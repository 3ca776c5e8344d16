#!/bin/sh
# test_view_escape.sh CUMULUS SCENE — run inside xvfb-run: `cumulus view` opens its window, ESC
# (sent to the window with xdotool) must make it exit 0 within a few seconds.
. "$(dirname "$0")/view_window.sh"
open_view "$1" "$2" --size 160x90
quit_view
