#!/usr/bin/env bash
# Reproduces the example policy and its retrain references from nothing but vlaforget's data
# commands and this folder's plain-PyTorch training (Debian's python3-torch):
#   1. the quickstart's store (the 4,000-episode tabletop benchmark, seed 0, with the bundled
#      bridge and PushT samples), indexed, split by the blue request (the base trains on its
#      train split, as the built-in base does), and the unsafe and spurious requests on the same
#      partition;
#   2. train.py on the blue train split -> OUT/base (module.pt, adapter.yaml, train.json);
#   3. train.py --exclude-forget on the unsafe and on the spurious train split -> OUT/retrain_unsafe,
#      OUT/retrain_spurious (the retrain-from-scratch references);
#   4. vlaf eval of the base on each request's test split, closed loop, into OUT/eval_*.json.
#
#   examples/pytorch_policy/make.sh [OUT [EPOCHS]]      (default out/pytorch_policy, 8 epochs)
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
out=${1:-$root/out/pytorch_policy}
epochs=${2:-8}
vlaf="$root/build/vlaf"
py=/usr/bin/python3
mkdir -p "$out"
if [[ ! -d "$out/store" ]]; then
  "$vlaf" synth tabletop --out "$out/synth" --episodes 4000 --seed 0 >/dev/null
  "$vlaf" ingest rlds "$out/synth/tabletop/1.0.0" --out "$out/store"
  "$vlaf" ingest rlds "$root/data/bridge_sample/bridge_dataset/1.0.0" --append --out "$out/store"
  "$vlaf" ingest lerobot "$root/data/pusht_sample" --name lerobot/pusht --cameras none \
    --instruction "push the T-shaped block onto the T-shaped target" --append --out "$out/store"
  "$vlaf" index embed "$out/store" >/dev/null
  "$vlaf" index build "$out/store" >/dev/null
fi
[[ -d "$out/splits_blue" ]] || "$vlaf" splits make "$out/store" --request "$root/configs/requests/tabletop_blue.yaml" --out "$out/splits_blue"
for r in unsafe spurious; do
  [[ -d "$out/splits_$r" ]] || "$vlaf" splits make "$out/store" --request "$root/configs/requests/tabletop_$r.yaml" \
    --out "$out/splits_$r" --partition-from "$out/splits_blue"
done
cd "$root/examples/pytorch_policy"
[[ -f "$out/base/module.pt" ]] || $py train.py --splits "$out/splits_blue" --out "$out/base" --epochs "$epochs"
for r in unsafe spurious; do
  [[ -f "$out/retrain_$r/module.pt" ]] || $py train.py --splits "$out/splits_$r" --out "$out/retrain_$r" \
    --epochs "$epochs" --exclude-forget
  "$vlaf" eval "$out/base" --splits "$out/splits_$r" --no-offline --forget-episodes 0 --max-episodes 200 \
    --probes 20 --json >"$out/eval_$r.json"
done
echo "$out/base"
