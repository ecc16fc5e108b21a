#!/usr/bin/env bash
# Sightline's quick start on a fresh Debian 12 machine, as root (idempotent, no prompts):
#   bash cmake/quickstart.sh demo   # install what is missing, build and fly the demo scenario
#   bash cmake/quickstart.sh test   # install what is missing, build everything, run the tests,
#                                   # then the sanitizer passes and the bounded fuzz runs
# CI runs `test` through .ci/run. The normal pass builds in build/, the others in build-asan/,
# build-tsan/ and build-fuzz/ (docs/testing.md, docs/fuzzing.md). SIGHTLINE_TEST_PASSES picks
# passes for a quicker local run, e.g. SIGHTLINE_TEST_PASSES="normal fuzz"; CI runs them all.
set -euo pipefail

repo_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "${repo_root}"

# Debian 12 packages the build, the tests and the tools need (python3-matplotlib: the plots;
# clang-14 and libclang-rt-14-dev: libFuzzer for the fuzz pass; chromium: the replay page's
# browser test, label "browser", run with the others by `ctest -LE heavy`; python3-pybind11,
# python3-dev, python3-numpy and python3-pytest: the Python module and its tests, label
# "python", run the same way: docs/python.md).
packages=(
  build-essential cmake pkg-config clang-14 libclang-rt-14-dev
  libeigen3-dev libfmt-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  coinor-libipopt-dev libcli11-dev libyaml-cpp-dev
  python3-matplotlib chromium
  python3-pybind11 python3-dev python3-numpy python3-pytest
)

usage() {
  echo "usage: bash cmake/quickstart.sh {demo|test}" >&2
  echo "  demo  build sightline_fly and fly examples/scenarios/demo.yaml (Release); plots and replay.html in build/flight" >&2
  echo "  test  build everything with warnings as errors and run ctest -LE heavy, then the" >&2
  echo "        ASan+UBSan, TSan and fuzz passes (SIGHTLINE_TEST_PASSES=\"normal asan tsan fuzz\")" >&2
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
  # One closed-loop flight of the demo (the paper's scene: through the poles and bars, a moving
  # cube to evade, the target in view): summary on stdout, log, plots and replay in build/flight.
  ./build/examples/sightline_fly -s examples/scenarios/demo.yaml -o build/flight
}

passes="${SIGHTLINE_TEST_PASSES:-normal asan tsan fuzz}"
# Sanitizer reports fail the test that caused them (halt_on_error); symbolised stack traces.
export ASAN_OPTIONS="halt_on_error=1:abort_on_error=1:detect_leaks=1:strict_string_checks=1:detect_stack_use_after_return=1"
export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1"
export TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1"  # clean without suppressions, Ipopt included
if [[ -x /usr/bin/llvm-symbolizer-14 ]]; then
  export ASAN_SYMBOLIZER_PATH=/usr/bin/llvm-symbolizer-14
fi
# Sanitizer builds: tests only, no tools or benchmarks (SIGHTLINE_SANITIZE in cmake/SightlineSanitize.cmake).
sanitizer_options=(-DCMAKE_BUILD_TYPE=Release -DSIGHTLINE_WARNINGS_AS_ERRORS=ON -DSIGHTLINE_BUILD_TESTS=ON
  -DSIGHTLINE_BUILD_EXAMPLES=OFF -DSIGHTLINE_BUILD_BENCHMARKS=OFF)

timed() {
  local start=${SECONDS}
  "$@"
  echo "quickstart: $1 took $((SECONDS - start)) s"
}

normal_pass() {
  cmake -S . -B build -DCMAKE_BUILD_TYPE=Release -DSIGHTLINE_WARNINGS_AS_ERRORS=ON \
    -DSIGHTLINE_BUILD_TESTS=ON -DSIGHTLINE_BUILD_EXAMPLES=ON -DSIGHTLINE_BUILD_BENCHMARKS=ON
  cmake --build build -j"${jobs}"
  # Campaigns are labelled "heavy" and run on request only.
  ctest --test-dir build --output-on-failure -j"${jobs}" -LE heavy
}

# Every gtest binary under AddressSanitizer + UndefinedBehaviorSanitizer. The header check and
# the package tests are left to the normal pass (compile-only / cmake-only: nothing to sanitize).
asan_pass() {
  cmake -S . -B build-asan "${sanitizer_options[@]}" -DSIGHTLINE_SANITIZE=address,undefined
  cmake --build build-asan --target sightline_tests -j"${jobs}"
  ctest --test-dir build-asan --output-on-failure -j"${jobs}" -LE 'heavy|package'
}

# The tests that run several solvers or flights on several threads, under ThreadSanitizer.
tsan_pass() {
  cmake -S . -B build-tsan "${sanitizer_options[@]}" -DSIGHTLINE_SANITIZE=thread
  cmake --build build-tsan --target test_campaign test_controller test_rti_threads test_ipopt_solver -j"${jobs}"
  ctest --test-dir build-tsan --output-on-failure -j"${jobs}" \
    -R '^(Campaign\.|Controller\.CampaignsFly|RtiSolver\.TwoInstances|Determinism\.TwoSolvers|IpoptSolver\.TwoSolvers)'
}

# libFuzzer (clang, ASan + UBSan): each target for SIGHTLINE_FUZZ_SECONDS from the seed corpus.
fuzz_pass() {
  cmake -S . -B build-fuzz "${sanitizer_options[@]}" -DCMAKE_CXX_COMPILER=clang++-14 \
    -DSIGHTLINE_SANITIZE=address,undefined -DSIGHTLINE_BUILD_FUZZERS=ON
  cmake --build build-fuzz --target fuzz_scenario fuzz_solver fuzz_tools -j"${jobs}"
  ctest --test-dir build-fuzz --output-on-failure -j"${jobs}" -L fuzz
}

run_tests() {
  local pass
  for pass in ${passes}; do
    case "${pass}" in
      normal | asan | tsan | fuzz) timed "${pass}_pass" ;;
      *)
        echo "quickstart: unknown pass '${pass}' in SIGHTLINE_TEST_PASSES (normal asan tsan fuzz)" >&2
        exit 2
        ;;
    esac
  done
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
