#pragma once
// The process-wide heap hooks behind the allocation counters of the tests
// (support/allocation_counter.hpp) and of the benchmarks (benchmarks/bench_common.hpp): a
// replacement global operator new, and, where glibc's allocator can be wrapped (not under a
// sanitizer, which replaces malloc itself), counting forwarders for malloc, calloc and realloc.
// Eigen code compiled into libsightline (RtiSolver<PaperOcp>: solvers/paper_rti_solver.hpp)
// allocates with malloc, which operator new does not see, and is built without the including
// binary's eigen_assert routing: the wrappers see every heap allocation in the process, the
// library's included. Defines the replacements: include it in one translation unit per binary.

#include <atomic>
#include <cstddef>
#include <cstdlib>
#include <new>

namespace sightline_heap {
inline std::atomic<long> g_news{0};         ///< operator new calls seen while counting
inline std::atomic<long> g_mallocs{0};      ///< malloc/calloc/realloc calls seen while counting
inline std::atomic<bool> g_counting{false};  ///< whether the hooks count (the counters switch it)

#if defined(__GLIBC__) && !defined(SIGHTLINE_SANITIZED)
inline constexpr bool kCountsMalloc = true;
#else
inline constexpr bool kCountsMalloc = false;
#endif

inline void count(std::atomic<long>& counter) noexcept {
  if (g_counting.load(std::memory_order_relaxed)) counter.fetch_add(1, std::memory_order_relaxed);
}
}  // namespace sightline_heap

#if defined(__GLIBC__) && !defined(SIGHTLINE_SANITIZED)
extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void __libc_free(void*);
void* malloc(std::size_t n) noexcept {
  sightline_heap::count(sightline_heap::g_mallocs);
  return __libc_malloc(n);
}
void* calloc(std::size_t count, std::size_t size) noexcept {
  sightline_heap::count(sightline_heap::g_mallocs);
  return __libc_calloc(count, size);
}
void* realloc(void* p, std::size_t n) noexcept {
  sightline_heap::count(sightline_heap::g_mallocs);
  return __libc_realloc(p, n);
}
void free(void* p) noexcept { __libc_free(p); }
}
#endif

// GCC pairs the inlined malloc/free of this replacement with new/delete and warns falsely.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void* operator new(std::size_t n) {
  sightline_heap::count(sightline_heap::g_news);
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
#pragma GCC diagnostic pop
