#!/usr/bin/env bash
# Render a report in headless Chromium (Debian's `chromium` package) and save a screenshot.
#   scripts/screenshot_report.sh OUT/report.html shot.png [WIDTHxHEIGHT] [--pdf report.pdf]
# The page is loaded from file:// with networking off, so a report that needed anything outside
# itself would show broken images here.
set -euo pipefail
if [ $# -lt 2 ]; then
  echo "usage: $0 REPORT.html SHOT.png [WIDTH,HEIGHT (default 1280,4000)] [PDF]" >&2
  exit 2
fi
html=$(readlink -f "$1"); shot=$(readlink -m "$2"); size=${3:-1280,4000}; pdf=${4:-}
[ -f "$html" ] || { echo "$0: $1: no such file" >&2; exit 2; }
browser=$(command -v chromium || command -v chromium-browser || command -v google-chrome || true)
[ -n "$browser" ] || { echo "$0: chromium not found (apt-get install -y chromium)" >&2; exit 2; }
profile=$(mktemp -d)
trap 'rm -rf "$profile"' EXIT
flags=(--headless --no-sandbox --disable-gpu --disable-background-networking
       --disable-component-update --disable-sync --no-first-run --hide-scrollbars
       --user-data-dir="$profile")
"$browser" "${flags[@]}" --screenshot="$shot" --window-size="$size" "file://$html" 2>/dev/null
if [ -n "$pdf" ]; then
  "$browser" "${flags[@]}" --no-pdf-header-footer --print-to-pdf="$(readlink -m "$pdf")" \
    "file://$html" 2>/dev/null
fi
ls -l "$shot" ${pdf:+"$pdf"}
