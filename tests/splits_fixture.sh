#!/usr/bin/env bash
# Builds the stores the splits tests share (once per test run, as a CTest fixture):
#   OUT/store     a 200-episode tabletop benchmark + the bundled pusht tables + the bridge shard,
#                 embedded and indexed;
#   OUT/dupstore  the tabletop episodes twice, the second time as dataset tabletop_copy, embedded
#                 and indexed (every episode has an exact copy: the leak check must find them).
set -euo pipefail
vlaf=$1 src=$2 out=$3
rm -rf "$out"
mkdir -p "$out"
"$vlaf" synth tabletop --out "$out/tabletop" --episodes 200 --seed 7 >/dev/null
"$vlaf" ingest rlds "$out/tabletop/tabletop/1.0.0" --out "$out/store" >/dev/null
"$vlaf" ingest lerobot "$src/data/pusht_sample" --name lerobot/pusht --cameras none \
  --instruction "push the T-shaped block onto the T-shaped target" --append --out "$out/store" >/dev/null
"$vlaf" ingest rlds "$src/data/bridge_sample/bridge_dataset/1.0.0" --append --out "$out/store" >/dev/null
"$vlaf" index embed "$out/store" >/dev/null
"$vlaf" index build "$out/store" >/dev/null
copy="$out/copy/tabletop_copy/1.0.0"
mkdir -p "$copy"
for f in "$out/tabletop/tabletop/1.0.0"/*; do
  name=$(basename "$f")
  cp "$f" "$copy/${name/#tabletop-/tabletop_copy-}"
done
sed -i 's/"name": *"tabletop"/"name": "tabletop_copy"/' "$copy/dataset_info.json"
"$vlaf" ingest rlds "$out/tabletop/tabletop/1.0.0" --out "$out/dupstore" >/dev/null
"$vlaf" ingest rlds "$copy" --append --out "$out/dupstore" >/dev/null
"$vlaf" index embed "$out/dupstore" >/dev/null
"$vlaf" index build "$out/dupstore" >/dev/null
