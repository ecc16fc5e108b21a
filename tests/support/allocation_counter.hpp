#pragma once
// Test-only proof that code does not touch the heap. Include it FIRST in a test file, before
// any header that pulls in Eigen, and in one translation unit per test binary: it replaces the
// global operator new and routes eigen_assert to a counter, because Release's NDEBUG would
// otherwise compile out Eigen's EIGEN_RUNTIME_NO_MALLOC check (and the test could not fail).
#define EIGEN_RUNTIME_NO_MALLOC
namespace sightline_test {
void eigen_assert_failed(const char* expr, const char* file, int line);
}
#define eigen_assert(x)                                                      \
  do {                                                                       \
    if (!(x)) ::sightline_test::eigen_assert_failed(#x, __FILE__, __LINE__); \
  } while (false)

#include <atomic>
#include <cstddef>
#include <cstdio>
#include <cstdlib>
#include <new>

#include <Eigen/Core>

namespace sightline_test {
inline std::atomic<long> g_eigen_assert_failures{0};
inline std::atomic<long> g_news{0};
inline std::atomic<long> g_mallocs{0};
inline std::atomic<bool> g_count_news{false};  // counting operator new and malloc

// Eigen code compiled into libsightline (RtiSolver<PaperOcp>: solvers/paper_rti_solver.hpp) is
// built without the eigen_assert routing above, so eigen() cannot see its heap use, and Eigen
// allocates with malloc, which operator new does not see either. Where glibc's allocator can be
// wrapped (not under a sanitizer, which replaces malloc itself), malloc, calloc and realloc are
// replaced below by counting forwarders to glibc's own: mallocs() sees every heap allocation in
// the process, the library's included.
#if defined(__GLIBC__) && !defined(SIGHTLINE_SANITIZED)
inline constexpr bool kCountsMalloc = true;
#else
inline constexpr bool kCountsMalloc = false;
#endif

inline void eigen_assert_failed(const char* expr, const char* file, int line) {
  ++g_eigen_assert_failures;
  std::fprintf(stderr, "eigen_assert failed: %s (%s:%d)\n", expr, file, line);
}

/// Counts heap allocations (Eigen's and operator new's) while alive or until stop().
class AllocationCounter {
 public:
  AllocationCounter() : eigen0_(g_eigen_assert_failures.load()), new0_(g_news.load()) {
    Eigen::internal::set_is_malloc_allowed(false);
    g_count_news = true;
  }
  ~AllocationCounter() { stop(); }
  AllocationCounter(const AllocationCounter&) = delete;
  AllocationCounter& operator=(const AllocationCounter&) = delete;
  void stop() {
    g_count_news = false;
    Eigen::internal::set_is_malloc_allowed(true);
  }
  [[nodiscard]] long eigen() const { return g_eigen_assert_failures.load() - eigen0_; }
  [[nodiscard]] long news() const { return g_news.load() - new0_; }
  /// malloc/calloc/realloc calls (0 where they cannot be counted: kCountsMalloc).
  [[nodiscard]] long mallocs() const { return g_mallocs.load() - malloc0_; }
  /// Everything seen: the three counts (an operator new is also a malloc: counted twice).
  [[nodiscard]] long all() const { return eigen() + news() + mallocs(); }

 private:
  long eigen0_, new0_, malloc0_ = g_mallocs.load();
};
}  // namespace sightline_test

#if defined(__GLIBC__) && !defined(SIGHTLINE_SANITIZED)
extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void __libc_free(void*);
void* malloc(std::size_t n) noexcept {
  if (sightline_test::g_count_news.load(std::memory_order_relaxed)) ++sightline_test::g_mallocs;
  return __libc_malloc(n);
}
void* calloc(std::size_t count, std::size_t size) noexcept {
  if (sightline_test::g_count_news.load(std::memory_order_relaxed)) ++sightline_test::g_mallocs;
  return __libc_calloc(count, size);
}
void* realloc(void* p, std::size_t n) noexcept {
  if (sightline_test::g_count_news.load(std::memory_order_relaxed)) ++sightline_test::g_mallocs;
  return __libc_realloc(p, n);
}
void free(void* p) noexcept { __libc_free(p); }
}
#endif

// GCC pairs the inlined malloc/free of this replacement with new/delete and warns falsely.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void* operator new(std::size_t n) {
  if (sightline_test::g_count_news.load()) ++sightline_test::g_news;
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
#pragma GCC diagnostic pop
