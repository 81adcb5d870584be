#!/usr/bin/env bash
# Installs every Debian 12 package vlaforget builds, tests or benchmarks with (clang and its
# runtime are for the libFuzzer targets, chromium for the report tests; node/npm and ffmpeg,
# used only to regenerate test fixtures, are not needed).
# Idempotent and quiet: when everything is already installed it prints nothing and touches nothing.
set -euo pipefail

packages=(
  cmake g++ pkg-config git
  libeigen3-dev libopencv-dev libpcl-dev libfcl-dev
  libtorch-dev libopenblas0-openmp libfaiss-dev libhnswlib-dev
  libprotobuf-dev protobuf-compiler libsentencepiece-dev libchipmunk-dev libblosc-dev libboost-dev
  libsnappy-dev libzstd-dev zlib1g-dev libthrift-dev thrift-compiler libxxhash-dev
  nlohmann-json3-dev libcli11-dev libspdlog-dev libfmt-dev libyaml-cpp-dev
  libgtest-dev libbenchmark-dev libopenmpi-dev openmpi-bin libturbojpeg0-dev
  python3 python3-numpy python3-torch python3-pil python3-xxhash
  clang libclang-rt-14-dev
  chromium
)

missing=()
for p in "${packages[@]}"; do
  status=$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null || true)
  [[ "$status" == "install ok installed" ]] || missing+=("$p")
done
[[ ${#missing[@]} -eq 0 ]] && exit 0

sudo=()
if [[ $(id -u) -ne 0 ]]; then
  command -v sudo >/dev/null || { echo "install-deps: need root or sudo to install: ${missing[*]}" >&2; exit 1; }
  sudo=(sudo)
fi
echo "install-deps: installing ${#missing[@]} packages: ${missing[*]}" >&2
"${sudo[@]}" apt-get update -qq >&2
DEBIAN_FRONTEND=noninteractive "${sudo[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
