#!/usr/bin/env bash
# Installs, builds and runs the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/build.sh
ctest --test-dir build --output-on-failure -j "$(nproc)"
# A short run of each fuzz target on its seed corpus (scripts/fuzz.sh 600 for the long runs).
scripts/fuzz.sh "${VLAF_FUZZ_SECONDS:-20}"
