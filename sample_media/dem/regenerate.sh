#!/usr/bin/env bash
# Regenerate sample_media/dem (the DEM-made sample lab of `kg demo`) exactly as it was made:
#   bash sample_media/dem/regenerate.sh            (about 7 minutes on two cores)
# 1. `kg synth --from-dem --quick` simulates the quick DEM lab (6 steel and 24 stalk-row
#    bounces, 3 slope videos, one quick pile photographed from 15 sides, one throw run of 8
#    stalks at 500 rpm) with the parameters of params.json and renders it (MJPG AVI, ~500 MB);
# 2. every AVI is re-encoded as H.264 MP4 (libx264 CRF 23, the ffmpeg of the imageio-ffmpeg
#    package: `pip install imageio-ffmpeg`; OpenCV's own build cannot encode H.264) and runs.csv
#    names the MP4s: 4-5 MB in all. Same frames, same fps; the lossy codec moves the measured
#    values by far less than the vision's own uncertainty (sample_media/README.md).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cp "$here/params.json" "$tmp/params.json"
kg synth "$tmp/lab" --from-dem --quick --params "$tmp/params.json" --seed 1
ffmpeg=$(python3 -c "import imageio_ffmpeg; print(imageio_ffmpeg.get_ffmpeg_exe())")
find "$tmp/lab" -name '*.avi' | while read -r f; do
  "$ffmpeg" -nostdin -y -loglevel error -i "$f" -c:v libx264 -preset slow -crf 23 \
    -pix_fmt yuv420p "${f%.avi}.mp4"
  rm "$f"
done
sed -i 's/\.avi,/.mp4,/' "$tmp/lab/runs.csv"
find "$here" -mindepth 1 -maxdepth 1 ! -name params.json ! -name README.md \
  ! -name regenerate.sh -exec rm -rf {} +
cp -r "$tmp/lab/." "$here/"
du -sh "$here"
