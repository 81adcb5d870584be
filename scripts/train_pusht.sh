#!/usr/bin/env bash
# Trains the shipped PushT policy (data/models/pusht_base, configs/models/pusht.yaml) on the real
# pusht_image demonstrations: Diffusion Policy's replay buffer ingested with `vlaf ingest zarr`,
# the paper's request (configs/requests/pusht_image_injected.yaml), 20 epochs with a snapshot per
# epoch, then the closed-loop evaluation beside it (data/models/pusht_base_eval.json). About an
# hour on 2 cores. docs/pusht.md has the results.
#
#   scripts/train_pusht.sh [ZARR [OUT]]
set -euo pipefail
cd "$(dirname "$0")/.."
zarr=${1:-../shared/data/pusht_zarr/pusht_cchi_v7_replay.zarr}
out=${2:-out/pusht}
scripts/build.sh
mkdir -p "$out"
build/vlaf ingest zarr "$zarr" --name lerobot/pusht_image --out "$out/store"
build/vlaf index embed "$out/store"
build/vlaf index build "$out/store"
build/vlaf splits make "$out/store" --request configs/requests/pusht_image_injected.yaml --out "$out/splits"
build/vlaf train --splits "$out/splits" --out "$out/model" --config configs/models/pusht.yaml \
  --snapshots "$out/model_epochs" --json > "$out/train.json"
build/vlaf eval "$out/model" --splits "$out/splits" --resets 50 --json > "$out/eval.json"
rm -rf data/models/pusht_base.tmp && cp -r "$out/model" data/models/pusht_base.tmp
rm -rf data/models/pusht_base && mv data/models/pusht_base.tmp data/models/pusht_base
cp "$out/eval.json" data/models/pusht_base_eval.json
du -sh data/models/pusht_base
