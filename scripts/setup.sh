#!/usr/bin/env bash
# Sets up a fresh Debian bookworm machine for dplan: installs the system packages, checks that
# libtorch will use OpenBLAS, and builds the release preset. Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."

PACKAGES=(
  build-essential cmake ninja-build pkg-config git
  libtorch-dev libopenblas0-pthread python3-torch python3-numpy python3-protobuf
  sumo sumo-tools
  libsqlite3-dev sqlite3 nlohmann-json3-dev libcli11-dev libspdlog-dev libfmt-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libboost-dev libgdal-dev libproj-dev libgeos-dev libeigen3-dev
  libprotobuf-dev protobuf-compiler zlib1g-dev libzstd-dev libssl-dev libzip-dev zipcmp zipmerge ziptool libgloo-dev
  libcairo2-dev libgif-dev chromium   # viz; chromium: the report's browser test (ffmpeg, optional: MP4)
  clang clang-format clang-tidy libclang-rt-14-dev
  pybind11-dev python3-dev python3-pytest   # the Python module (docs/python.md) and its tests
)

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${#missing[@]} packages: ${missing[*]}"
  $SUDO apt-get update
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y --no-install-recommends "${missing[@]}"
else
  echo "setup: all ${#PACKAGES[@]} packages already installed"
fi

# libtorch calls the BLAS through libblas.so.3; on Debian that is an alternative that must point
# at OpenBLAS, or matrix products run on the reference BLAS (about 8x slower).
blas=$(readlink -f /usr/lib/x86_64-linux-gnu/libblas.so.3 2>/dev/null || true)
case "$blas" in
  *openblas*) echo "setup: BLAS ok: $blas" ;;
  *)
    echo "setup: WARNING: libblas.so.3 resolves to '${blas:-nothing}', not OpenBLAS."
    echo "setup:          libtorch will be about 8x slower. Fix with:"
    echo "setup:          sudo update-alternatives --set libblas.so.3-x86_64-linux-gnu /usr/lib/x86_64-linux-gnu/openblas-pthread/libblas.so.3"
    ;;
esac

export SUMO_HOME=/usr/share/sumo
cmake --preset release
cmake --build --preset release -j "$(nproc)"
echo "setup: built build/release/bin/dplan"
./build/release/bin/dplan --version | sed 's/^/setup: /'
if ! ./build/release/bin/dplan --version | grep -q "BLAS: OpenBLAS"; then
  echo "setup: WARNING: dplan does not see OpenBLAS at run time (see above)."
fi
