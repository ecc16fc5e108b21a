// libFuzzer target: sightline_fuzz::tools_one_input (tests/fuzz/tools_harness.hpp) on every
// input; a broken contract aborts with its description. Run: docs/fuzzing.md.
#include <cstdio>
#include <cstdlib>

#include "tools_harness.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string bad = sightline_fuzz::tools_one_input(data, size);
  if (!bad.empty()) {
    std::fprintf(stderr, "fuzz_tools: contract broken: %s\n", bad.c_str());
    std::abort();
  }
  return 0;
}
