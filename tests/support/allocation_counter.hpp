#pragma once
// Test-only proof that code does not touch the heap. Include it FIRST in a test file, before
// any header that pulls in Eigen, and in one translation unit per test binary: it replaces the
// global operator new and malloc (support/heap_hooks.hpp) and routes eigen_assert to a counter,
// because Release's NDEBUG would otherwise compile out Eigen's EIGEN_RUNTIME_NO_MALLOC check
// (and the test could not fail).
#define EIGEN_RUNTIME_NO_MALLOC
namespace sightline_test {
void eigen_assert_failed(const char* expr, const char* file, int line);
}
#define eigen_assert(x)                                                      \
  do {                                                                       \
    if (!(x)) ::sightline_test::eigen_assert_failed(#x, __FILE__, __LINE__); \
  } while (false)

#include <atomic>
#include <cstdio>

#include <Eigen/Core>

#include "support/heap_hooks.hpp"

namespace sightline_test {
inline std::atomic<long> g_eigen_assert_failures{0};
using sightline_heap::kCountsMalloc;

inline void eigen_assert_failed(const char* expr, const char* file, int line) {
  ++g_eigen_assert_failures;
  std::fprintf(stderr, "eigen_assert failed: %s (%s:%d)\n", expr, file, line);
}

/// Counts heap allocations (Eigen's and operator new's) while alive or until stop().
class AllocationCounter {
 public:
  AllocationCounter()
      : eigen0_(g_eigen_assert_failures.load()), new0_(sightline_heap::g_news.load()),
        malloc0_(sightline_heap::g_mallocs.load()) {
    Eigen::internal::set_is_malloc_allowed(false);
    sightline_heap::g_counting = true;
  }
  ~AllocationCounter() { stop(); }
  AllocationCounter(const AllocationCounter&) = delete;
  AllocationCounter& operator=(const AllocationCounter&) = delete;
  void stop() {
    sightline_heap::g_counting = false;
    Eigen::internal::set_is_malloc_allowed(true);
  }
  [[nodiscard]] long eigen() const { return g_eigen_assert_failures.load() - eigen0_; }
  [[nodiscard]] long news() const { return sightline_heap::g_news.load() - new0_; }
  /// malloc/calloc/realloc calls (0 where they cannot be counted: kCountsMalloc).
  [[nodiscard]] long mallocs() const { return sightline_heap::g_mallocs.load() - malloc0_; }
  /// Everything seen: the three counts (an operator new is also a malloc: counted twice).
  [[nodiscard]] long all() const { return eigen() + news() + mallocs(); }

 private:
  long eigen0_, new0_, malloc0_;
};
}  // namespace sightline_test
