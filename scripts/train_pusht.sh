#!/usr/bin/env bash
# Trains the shipped PushT policy (data/models/pusht_base: examples/pusht_policy, a flow-matching
# policy on the recorded state, exported with TorchScript) on the train split of the paper's
# request (configs/requests/pusht_image_injected.yaml) over Diffusion Policy's replay buffer,
# ingested with `vlaf ingest zarr`; then evaluates it in closed loop on the test split's starts
# and 100 seeded resets (data/models/pusht_base_eval.json). With --all it trains the same policy
# on all 206 demonstrations instead (Diffusion Policy's setting) into OUT/model_all, and ships
# nothing. EPOCHS epochs (default 300) took 8 min for the shipped base (one thread, sharing 2 cores
# with a second training). docs/pusht.md has the results.
#
#   scripts/train_pusht.sh [--all] [ZARR [OUT [EPOCHS]]]
set -euo pipefail
cd "$(dirname "$0")/.."
all=0
if [[ "${1:-}" == "--all" ]]; then all=1; shift; fi
zarr=${1:-../shared/data/pusht_zarr/pusht_cchi_v7_replay.zarr}
out=${2:-out/pusht}
epochs=${3:-300}
scripts/build.sh
mkdir -p "$out"
if [[ ! -f "$out/splits/splits.json" ]]; then
  build/vlaf ingest zarr "$zarr" --name lerobot/pusht_image --out "$out/store"
  build/vlaf index embed "$out/store"
  build/vlaf index build "$out/store"
  build/vlaf splits make "$out/store" --request configs/requests/pusht_image_injected.yaml --out "$out/splits"
fi
if [[ $all == 1 ]]; then
  /usr/bin/python3 examples/pusht_policy/train.py --splits "$out/splits" --out "$out/model_all" --all --epochs "$epochs" \
    --snapshots "$out/model_all_epochs" --snapshot-every 50
  build/vlaf eval "$out/model_all" --splits "$out/splits" --no-offline --resets 100 --json > "$out/eval_all.json"
  exit 0
fi
/usr/bin/python3 examples/pusht_policy/train.py --splits "$out/splits" --out "$out/model" --epochs "$epochs" \
  --snapshots "$out/model_epochs" --snapshot-every 50
build/vlaf eval "$out/model" --splits "$out/splits" --resets 100 --json > "$out/eval.json"
rm -rf data/models/pusht_base.tmp && cp -r "$out/model" data/models/pusht_base.tmp
rm -rf data/models/pusht_base && mv data/models/pusht_base.tmp data/models/pusht_base
cp "$out/eval.json" data/models/pusht_base_eval.json
du -sh data/models/pusht_base
