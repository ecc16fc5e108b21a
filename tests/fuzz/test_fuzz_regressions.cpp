// The fuzz targets' contracts on every committed input: the seed corpus (tests/fuzz/corpus/)
// and each input that once broke a contract (tests/fuzz/regressions/, named after the bug).
// Runs in the default suite with any compiler; the fuzzers themselves: docs/fuzzing.md.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "fuzz/harness.hpp"
#include "fuzz/tools_harness.hpp"

namespace {

namespace fs = std::filesystem;

std::vector<fs::path> inputs(const std::string& target) {
  std::vector<fs::path> files;
  for (const char* kind : {"corpus", "regressions"}) {
    const fs::path dir = fs::path(SIGHTLINE_FUZZ_DIR) / kind / target;
    if (!fs::is_directory(dir)) continue;
    for (const auto& e : fs::directory_iterator(dir))
      if (e.is_regular_file() && e.path().filename() != "README.md") files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  return files;
}

std::string read(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

template <class F>
void replay(const std::string& target, std::size_t at_least, F one_input) {
  const auto files = inputs(target);
  ASSERT_GE(files.size(), at_least) << "inputs of " << target << " under " << SIGHTLINE_FUZZ_DIR;
  for (const fs::path& p : files) {
    const std::string bytes = read(p);
    EXPECT_EQ(one_input(reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size()), "") << p;
  }
}

TEST(FuzzRegressions, ScenarioLoaderKeepsItsContract) {
  replay("scenario", 4, sightline_fuzz::scenario_one_input);
}

TEST(FuzzRegressions, SolverControlStepKeepsItsContract) {
  replay("solver", 4, sightline_fuzz::solver_one_input);
}

TEST(FuzzRegressions, ToolsKeepTheirContract) {
  replay("tools", 12, sightline_fuzz::tools_one_input);
}

// The tools' harness sees a rejection that names no field, and checks the flight it flies.
TEST(FuzzRegressions, ToolsHarnessTellsRejectionsFromFlights) {
  const auto run = [](const std::string& text) {
    return sightline_fuzz::tools_one_input(reinterpret_cast<const std::uint8_t*>(text.data()), text.size());
  };
  EXPECT_EQ(run("--seed -1\n"), "");                          // CLI11 names --seed
  EXPECT_EQ(run("\ncamera: {pitch: 1.5}\n"), "");            // ScenarioError names camera.pitch
  EXPECT_EQ(run("--goals 2 --dynamic-delay 0.2\n"), "");      // flies, every command finite
  EXPECT_EQ(run("-s /nonexistent.yaml\n"), "");               // a file option (CLI11 rejects it anyway)
}

// The harness itself can fail: a command outside the bounds or an escaping exception is seen.
TEST(FuzzRegressions, HarnessRejectsWhatBreaksTheContract) {
  const std::string not_yaml = "vehicle: {mass: [";
  EXPECT_EQ(sightline_fuzz::scenario_one_input(reinterpret_cast<const std::uint8_t*>(not_yaml.data()),
                                               not_yaml.size()),
            "");  // rejected with ScenarioError: kept
  sightline_fuzz::ByteReader r(nullptr, 0);
  EXPECT_TRUE(r.empty());
  EXPECT_EQ(r.number(), 0.0);
  const std::uint8_t nan_then_moderate[] = {0, 5, 0x03, 0xE8};  // NaN, then 1000 * 1e-3
  sightline_fuzz::ByteReader q(nan_then_moderate, sizeof nan_then_moderate);
  EXPECT_TRUE(std::isnan(q.number()));
  EXPECT_DOUBLE_EQ(q.number(), 1.0);
}

}  // namespace
