#!/usr/bin/env bash
# (Re)creates datasets/ and expected.json. Needs node >= 18, npm, ffmpeg + ffprobe (libx264, libaom-av1).
# generate.mjs writes the parquet files (parquet-wasm) and drives ffmpeg for PNG/MP4, then verifies all.
set -euo pipefail
cd "$(dirname "$0")"
for tool in node npm ffmpeg ffprobe; do command -v "$tool" >/dev/null || { echo "missing $tool" >&2; exit 1; }; done
for enc in libx264 libaom-av1; do ffmpeg -hide_banner -encoders 2>/dev/null | grep " $enc " >/dev/null || { echo "ffmpeg lacks $enc" >&2; exit 1; }; done
[ -d node_modules/parquet-wasm ] || npm ci --no-audit --no-fund
node generate.mjs
# summary: codec / frames / first pts of every mp4
find datasets -name '*.mp4' | sort | while read -r f; do
  printf '%-72s %s\n' "$f" "$(ffprobe -v error -select_streams v:0 -count_frames -show_entries stream=codec_name,pix_fmt,nb_read_frames -of csv=p=0 "$f")"
done
du -sh datasets expected.json
