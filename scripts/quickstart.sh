#!/usr/bin/env bash
# The main job on the bundled default: installs, builds, then runs the quickstart pipeline
# (configs/pipelines/quickstart.yaml) into out/quickstart/: the generated 4,000-episode tabletop
# benchmark plus the bundled OXE bridge and lerobot/pusht samples, the "blue" forget request, the
# shipped base policy (data/models/tabletop_base; trained instead when the training data differ),
# triage, VLA-Forget and GA with their audit, and out/quickstart/report.html. A second run skips
# every stage that is unchanged. It builds only the vlaf binary (and the sentencepiece module it
# loads); scripts/test.sh builds everything, tests and benchmarks included.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/build.sh vlaf >&2
build/vlaf run configs/pipelines/quickstart.yaml --out out/quickstart "$@"
