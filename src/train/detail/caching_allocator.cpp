#include "caching_allocator.hpp"

#include <c10/core/Allocator.h>
#include <c10/core/CPUAllocator.h>
#include <unistd.h>

#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <new>
#include <unordered_map>
#include <vector>

#include "dplan/train/trainer.hpp"

namespace dplan::train {

namespace {

constexpr std::size_t kMinCached = std::size_t{128} << 10;
constexpr std::size_t kAlignment = 64;

// Size classes: 8 per power of two, so a class wastes at most 1/8.
std::size_t size_class(std::size_t n) {
  std::size_t p = 1;
  while (p * 2 <= n) p *= 2;
  const std::size_t step = p / 8;
  return (n + step - 1) / step * step;
}

struct Pool {
  std::mutex mu;
  std::unordered_map<std::size_t, std::vector<void*>> free;  // by class
  std::unordered_map<void*, std::size_t> live;               // pointer -> class
  std::size_t cached = 0, cap = 0;
};

Pool& pool() {
  static Pool* p = new Pool();  // never destroyed: tensors may be freed during exit
  return *p;
}

void release(void* ptr) {
  Pool& p = pool();
  std::lock_guard<std::mutex> lock(p.mu);
  const auto it = p.live.find(ptr);
  if (it == p.live.end()) {  // a small buffer, freed through raw_deleter()
    std::free(ptr);
    return;
  }
  const std::size_t cls = it->second;
  p.live.erase(it);
  if (p.cached + cls > p.cap) {
    std::free(ptr);
    return;
  }
  p.free[cls].push_back(ptr);
  p.cached += cls;
}

void* acquire(std::size_t cls) {
  Pool& p = pool();
  {
    std::lock_guard<std::mutex> lock(p.mu);
    auto it = p.free.find(cls);
    if (it != p.free.end() && !it->second.empty()) {
      void* ptr = it->second.back();
      it->second.pop_back();
      p.cached -= cls;
      p.live.emplace(ptr, cls);
      return ptr;
    }
  }
  void* ptr = nullptr;
  if (posix_memalign(&ptr, kAlignment, cls) != 0) {
    // Out of memory with buffers cached: give them back and try once more.
    {
      std::lock_guard<std::mutex> lock(p.mu);
      for (auto& [c, v] : p.free)
        for (void* q : v) std::free(q);
      p.free.clear();
      p.cached = 0;
    }
    if (posix_memalign(&ptr, kAlignment, cls) != 0) throw std::bad_alloc();
  }
  std::lock_guard<std::mutex> lock(p.mu);
  p.live.emplace(ptr, cls);
  return ptr;
}

void small_free(void* ptr) { std::free(ptr); }

// libtorch 1.13 declares `allocate(size_t) const`; 2.3 and later `allocate(size_t)` and a pure
// `copy_data`. Both overloads are defined, without `override`, so that whichever the headers
// declare is the one overridden.
class CachingCpuAllocator final : public c10::Allocator {
 public:
#if defined(__clang__)
#pragma clang diagnostic push
#pragma clang diagnostic ignored "-Winconsistent-missing-override"
#pragma clang diagnostic ignored "-Woverloaded-virtual"
#endif
  c10::DataPtr allocate(std::size_t n) const { return make(n); }  // NOLINT(modernize-use-override)
  c10::DataPtr allocate(std::size_t n) { return make(n); }        // NOLINT(modernize-use-override)
  void copy_data(void* dest, const void* src, std::size_t count) const {  // NOLINT
    std::memcpy(dest, src, count);
  }
#if defined(__clang__)
#pragma clang diagnostic pop
#endif
  c10::DeleterFnPtr raw_deleter() const override { return &release; }

 private:
  static c10::DataPtr make(std::size_t n) {
    const c10::Device cpu(c10::DeviceType::CPU);
    if (n < kMinCached) {
      void* ptr = nullptr;
      if (posix_memalign(&ptr, kAlignment, n == 0 ? kAlignment : n) != 0) throw std::bad_alloc();
      return {ptr, ptr, &small_free, cpu};
    }
    void* ptr = acquire(size_class(n));
    return {ptr, ptr, &release, cpu};
  }
};

std::atomic<std::int64_t>& cap_setting() {
  static std::atomic<std::int64_t> mb{-1};  // -1: the default
  return mb;
}

}  // namespace

void set_cpu_cache_limit_mb(std::int64_t mb) { cap_setting().store(mb); }

namespace detail {

void install_caching_cpu_allocator() {
  static std::once_flag once;
  std::call_once(once, [] {
    // Default cap: half the physical memory (the paper config at batch 128 holds 10 GiB).
    std::int64_t cap_mb = cap_setting().load();
    if (cap_mb < 0) {
      cap_mb =
          static_cast<std::int64_t>(static_cast<std::size_t>(::sysconf(_SC_PHYS_PAGES)) *
                                        static_cast<std::size_t>(::sysconf(_SC_PAGESIZE)) / 2 >>
                                    20);
      if (cap_mb <= 0) cap_mb = 8192;
    }
    if (cap_mb == 0) return;
    pool().cap = static_cast<std::size_t>(cap_mb) << 20;
    static CachingCpuAllocator allocator;
    c10::SetCPUAllocator(&allocator, /*priority=*/1);
  });
}

}  // namespace detail
}  // namespace dplan::train
