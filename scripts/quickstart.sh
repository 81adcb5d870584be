#!/usr/bin/env bash
# The main job on the bundled default: installs, builds, then runs every stage that exists on
# the bundled samples. Outputs go to out/quickstart/.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/build.sh >&2
out=out/quickstart
mkdir -p "$out"
echo "== ingest: the bundled OXE bridge shard (data/bridge_sample) -> $out/store" >&2
build/vlaf ingest rlds data/bridge_sample/bridge_dataset/1.0.0 --out "$out/store"
echo "== ingest: the bundled lerobot/pusht v3.0 tables, with the paper's injected instruction" >&2
build/vlaf ingest lerobot data/pusht_sample --name lerobot/pusht --cameras none \
  --instruction "push the T-shaped block onto the T-shaped target" --append --out "$out/store"
echo "== synth: a small tabletop benchmark with planted slices -> $out/tabletop" >&2
build/vlaf synth tabletop --out "$out/tabletop" --episodes 300 --seed 0
build/vlaf ingest rlds "$out/tabletop/tabletop/1.0.0" --append --out "$out/store"
echo "== sim eval: the scripted expert and a random policy, closed loop on the test split" >&2
build/vlaf sim eval "$out/tabletop" --policy expert --traces "$out/traces" --trace-count 4
build/vlaf sim eval "$out/tabletop" --policy random
echo "== index: embed and index every episode, then the neighbours of the first tabletop one" >&2
build/vlaf index embed "$out/store"
build/vlaf index build "$out/store"
build/vlaf index neighbours "$out/store" --episode 231 --channel visual -k 5
echo "== splits: forget the tabletop benchmark's blue object; an HTML report to inspect them" >&2
build/vlaf splits make "$out/store" --request configs/requests/tabletop_blue.yaml --out "$out/splits"
build/vlaf splits report "$out/splits" --out "$out/splits_report.html"
echo "== store verify" >&2
build/vlaf store verify "$out/store"
echo "== store info" >&2
build/vlaf store info "$out/store"
