#!/usr/bin/env bash
# Sightline's quick start on a fresh Debian 12 machine, as root (idempotent, no prompts):
#   bash cmake/quickstart.sh demo   # install what is missing, build and fly the default scenario
#   bash cmake/quickstart.sh test   # install what is missing, build everything, run the tests
# CI runs `test` through .ci/run. Both build in build/ at the repository root.
set -euo pipefail

repo_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "${repo_root}"

# Debian 12 packages the build, the tests and the tools need (python3-matplotlib: the plots).
packages=(
  build-essential cmake pkg-config
  libeigen3-dev libfmt-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  coinor-libipopt-dev libcli11-dev libyaml-cpp-dev
  python3-matplotlib
)

usage() {
  echo "usage: bash cmake/quickstart.sh {demo|test}" >&2
  echo "  demo  build sightline_fly and fly the default scenario (Release); plots in build/flight" >&2
  echo "  test  build everything with warnings as errors and run ctest -LE heavy" >&2
}

install_missing_packages() {
  local missing=() pkg status
  for pkg in "${packages[@]}"; do
    status="$(dpkg-query -W -f='${Status}' "${pkg}" 2>/dev/null || true)"
    if [[ "${status}" != "install ok installed" ]]; then
      missing+=("${pkg}")
    fi
  done
  if ((${#missing[@]} == 0)); then
    return 0
  fi
  if [[ "$(id -u)" -ne 0 ]]; then
    echo "quickstart: these Debian packages are missing: ${missing[*]}" >&2
    echo "quickstart: run this script as root, or install them first:" >&2
    echo "  apt-get install --no-install-recommends ${missing[*]}" >&2
    exit 1
  fi
  echo "quickstart: installing ${missing[*]}"
  apt-get update
  DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "${missing[@]}"
}

jobs="$(nproc)"

demo() {
  cmake -S . -B build -DCMAKE_BUILD_TYPE=Release -DSIGHTLINE_BUILD_EXAMPLES=ON
  cmake --build build --target sightline_fly -j"${jobs}"
  # One closed-loop flight of the paper's scene: summary on stdout, log and plots in build/flight.
  ./build/examples/sightline_fly -o build/flight
}

run_tests() {
  cmake -S . -B build -DCMAKE_BUILD_TYPE=Release -DSIGHTLINE_WARNINGS_AS_ERRORS=ON \
    -DSIGHTLINE_BUILD_TESTS=ON -DSIGHTLINE_BUILD_EXAMPLES=ON -DSIGHTLINE_BUILD_BENCHMARKS=ON
  cmake --build build -j"${jobs}"
  # Campaigns are labelled "heavy" and run on request only.
  ctest --test-dir build --output-on-failure -j"${jobs}" -LE heavy
}

if (($# != 1)); then
  usage
  exit 2
fi
case "$1" in
  demo)
    install_missing_packages
    demo
    ;;
  test)
    install_missing_packages
    run_tests
    ;;
  -h | --help)
    usage
    ;;
  *)
    usage
    exit 2
    ;;
esac
