#!/usr/bin/env bash
# bench/scale: a generated store of EPISODES episodes through embed -> index build -> splits
# (boundary set, mismatch pairs and leak check for the 10% whose instruction says "blue"), on
# one machine, with the wall time and peak memory of each stage (from /proc, see stage()).
#
# usage: bench/scale_pipeline.sh OUT [EPISODES] [FRAMES] [IMAGES] [--json] [--keep] [--baseline FILE]
#   defaults: 1000000 episodes, 10 frames, 1 (one 16x16 JPEG per frame; 0: no images)
#   --baseline FILE: a --json result of an earlier run (another commit, another index); each
#   stage is printed beside it with the ratio, and the JSON gains "baseline" and "speedup".
# Needs the build (build/vlaf, build/bench/make_scale_store) and about 4 GB of disk per 10^6
# episodes with images. Prints a table; --json prints it as JSON on stdout instead.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
json=0 keep=0 baseline=
args=()
while [ $# -gt 0 ]; do
  case $1 in
    --json) json=1 ;;
    --keep) keep=1 ;;  # keep OUT and skip the stages that finished there (after a failed stage)
    --baseline) baseline=$(realpath "$2"); shift ;;
    *) args+=("$1") ;;
  esac
  shift
done
[ -z "$baseline" ] || [ -r "$baseline" ] || { echo "$0: cannot read the baseline $baseline" >&2; exit 2; }
[ "${#args[@]}" -ge 1 ] || { echo "usage: $0 OUT [EPISODES] [FRAMES] [IMAGES] [--json]" >&2; exit 2; }
out=${args[0]} episodes=${args[1]:-1000000} frames=${args[2]:-10} images=${args[3]:-1}
vlaf=$here/build/vlaf
mkdir -p "$out"
[ "$keep" = 1 ] || rm -rf "$out/store" "$out/store.index" "$out/splits" "$out"/time.*
cat > "$out/request.yaml" <<YAML
name: scale-blue
description: forget the blue objects of the generated scale store (10% of its episodes)
select:
  dataset: scale
  instruction: {word: blue}
seed: 0
YAML

# stage NAME COMMAND...: runs it, output to OUT/NAME.log, and writes OUT/time.NAME: seconds, the
# peak resident set (VmHWM, KiB) and the peak of its anonymous part (RssAnon, KiB, sampled every
# 0.2 s). The resident set counts the pages of the memory-mapped store a stage has touched, which
# the kernel may drop at any time; the anonymous part is what the stage itself holds.
stage() {
  local name=$1
  shift
  [ "$keep" = 1 ] && [ -f "$out/time.$name" ] && return 0
  local start anon=0 hwm=0 now
  start=$(date +%s.%N)
  "$@" >"$out/$name.log" 2>&1 &
  local pid=$!
  while kill -0 "$pid" 2>/dev/null; do
    if [ -r "/proc/$pid/status" ]; then
      now=$(awk '/^RssAnon:/ {print $2}' "/proc/$pid/status" 2>/dev/null || echo 0)
      [ -n "$now" ] && [ "$now" -gt "$anon" ] && anon=$now
      now=$(awk '/^VmHWM:/ {print $2}' "/proc/$pid/status" 2>/dev/null || echo 0)
      [ -n "$now" ] && [ "$now" -gt "$hwm" ] && hwm=$now
    fi
    sleep 0.2
  done
  wait "$pid" || { echo "stage $name failed; see $out/$name.log" >&2; tail -5 "$out/$name.log" >&2; exit 1; }
  echo "$(awk -v a="$start" -v b="$(date +%s.%N)" 'BEGIN {print b - a}') $hwm $anon" >"$out/time.$name"
}
stage generate "$here/build/bench/make_scale_store" "$out/store" "$episodes" "$frames" "$images"
stage embed "$vlaf" index embed "$out/store"
stage index_build "$vlaf" index build "$out/store"
stage splits "$vlaf" splits make "$out/store" --request "$out/request.yaml" --out "$out/splits"

/usr/bin/python3 - "$out" "$episodes" "$frames" "$images" "$json" "$baseline" <<'PY'
import json, os, sys
out, episodes, frames, images, as_json = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4] == "1", sys.argv[5] == "1"
baseline = json.load(open(sys.argv[6])) if sys.argv[6] else None
rows = []
for stage in ("generate", "embed", "index_build", "splits"):
    secs, hwm, anon = open(f"{out}/time.{stage}").read().split()
    rows.append({"stage": stage, "seconds": float(secs), "peak_rss_mib": int(hwm) / 1024,
                 "peak_anon_mib": int(anon) / 1024})
splits = json.load(open(f"{out}/splits/splits.json"))
disk = {name: sum(os.path.getsize(os.path.join(d, f)) for d, _, fs in os.walk(f"{out}/{name}") for f in fs)
        for name in ("store", "store.index", "splits")}
result = {"bench": "scale_pipeline", "episodes": episodes, "frames_per_episode": frames, "images": images,
          "cores": os.cpu_count(), "stages": rows, "disk_bytes": disk,
          "selected": splits.get("selected"), "counts": splits.get("counts")}
before = {r["stage"]: r for r in baseline["stages"]} if baseline else {}
if baseline:
    result["baseline"] = baseline
    result["speedup"] = {r["stage"]: before[r["stage"]]["seconds"] / r["seconds"] for r in rows if r["stage"] in before}
if as_json:
    print(json.dumps(result, indent=1))
else:
    print(f"scale pipeline: {episodes} episodes x {frames} frames, images {'16x16 JPEG' if images else 'none'}, "
          f"{os.cpu_count()} cores")
    for r in rows:
        beside = ""
        if r["stage"] in before:
            b = before[r["stage"]]
            beside = (f"   baseline {b['seconds']:9.1f} s ({b['seconds'] / r['seconds']:.2f}x), "
                      f"peak RSS {b['peak_rss_mib']:8.0f} MiB")
        print(f"  {r['stage']:<12} {r['seconds']:9.1f} s   peak RSS {r['peak_rss_mib']:8.0f} MiB, "
              f"of it anonymous {r['peak_anon_mib']:8.0f} MiB{beside}")
    print("  disk: " + ", ".join(f"{k} {v / 2**20:.0f} MiB" for k, v in disk.items()))
    print(f"  selected {result['selected']}; counts {json.dumps(result['counts'])}")
PY
