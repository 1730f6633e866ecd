#include "train/runtime.h"

#include <ATen/Parallel.h>
#include <c10/core/Allocator.h>
#include <c10/core/CPUAllocator.h>
#include <dlfcn.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <mutex>
#include <new>
#include <vector>

namespace pn4d::train {
namespace {

constexpr size_t kAlignment = 64;
constexpr size_t kLargeBlock = size_t{1} << 20;  // from here on: cached, 2 MiB granules
constexpr size_t kGranule = size_t{2} << 20;     // one transparent huge page
constexpr size_t kCacheLimit = size_t{6} << 30;  // free bytes kept before letting go

// The size of the block that holds n bytes: whole granules, and past 8
// granules the next eighth of a power of two, so that the shapes of
// batches of varying length (a time warp) share blocks at a cost of at
// most 12.5% of their bytes.
size_t BlockSize(size_t n) {
  size_t granules = (n + kGranule - 1) / kGranule;
  if (granules > 8) {
    size_t power = 1;
    while (power * 2 <= granules) power *= 2;
    const size_t step = power / 8;
    granules = (granules + step - 1) / step * step;
  }
  return granules * kGranule;
}

// Large blocks are mapped once, advised onto huge pages, and kept by size
// for the next request of that size: a training step asks for the same
// shapes every time, so after the first step no block is mapped, zeroed by
// the kernel or faulted in again. Small blocks go to the C library.
class CachingCpuAllocator final : public c10::Allocator {
 public:
  c10::DataPtr allocate(size_t n) const override {
    if (n < kLargeBlock) {
      void* p = std::aligned_alloc(kAlignment, (n + kAlignment - 1) / kAlignment * kAlignment);
      if (p == nullptr && n > 0) throw std::bad_alloc();
      return {p, p, &FreeSmall, c10::Device(c10::DeviceType::CPU)};
    }
    void* p = Instance().Take(BlockSize(n));
    return {p, p, &FreeLarge, c10::Device(c10::DeviceType::CPU)};
  }

  c10::DeleterFnPtr raw_deleter() const override { return &Free; }

  static CachingCpuAllocator& Instance() {
    static CachingCpuAllocator* allocator = new CachingCpuAllocator;  // outlives every tensor
    return *allocator;
  }

 private:
  // Tensors carry the deleter of their kind, so freeing one of the many
  // small blocks takes no lock. raw_deallocate needs one deleter for both:
  // `Free` asks the cache whose block it is.
  static void FreeSmall(void* p) { std::free(p); }
  static void FreeLarge(void* p) { Instance().Give(p); }
  static void Free(void* p) {
    if (p != nullptr && !Instance().Give(p)) std::free(p);
  }

  void* Take(size_t size) {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = free_.find(size);
    if (it != free_.end() && !it->second.empty()) {
      void* p = it->second.back();
      it->second.pop_back();
      free_bytes_ -= size;
      return p;
    }
    if (free_bytes_ + size > kCacheLimit) ReleaseAll();  // shapes changed: start over
    void* p = mmap(nullptr, size, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (p == MAP_FAILED) {
      ReleaseAll();
      p = mmap(nullptr, size, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
      if (p == MAP_FAILED) throw std::bad_alloc();
    }
    madvise(p, size, MADV_HUGEPAGE);  // advice only: fine if the kernel says no
    size_of_[p] = size;
    return p;
  }

  // False when `p` is not a cached block (a small one, from the C library).
  bool Give(void* p) {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = size_of_.find(p);
    if (it == size_of_.end()) return false;
    free_[it->second].push_back(p);
    free_bytes_ += it->second;
    return true;
  }

  void ReleaseAll() {  // mutex_ held
    for (auto& [size, blocks] : free_) {
      for (void* p : blocks) {
        munmap(p, size);
        size_of_.erase(p);
      }
    }
    free_.clear();
    free_bytes_ = 0;
  }

  std::mutex mutex_;
  std::map<void*, size_t> size_of_;            // every mapped block, in use or free
  std::map<size_t, std::vector<void*>> free_;  // free blocks by size
  size_t free_bytes_ = 0;
};

}  // namespace

void SetComputeThreads(int threads) {
  at::set_num_threads(threads);
  // Debian links libtorch against the generic libblas.so.3; whether that is
  // OpenBLAS is decided by the alternatives system at run time, so look the
  // setter up instead of linking it.
  using SetThreads = void (*)(int);
  if (void* fn = dlsym(RTLD_DEFAULT, "openblas_set_num_threads")) {
    reinterpret_cast<SetThreads>(fn)(threads);
  }
}

void RerunWithPassiveOpenMpWait(char** argv) {
  if (std::getenv("OMP_WAIT_POLICY") != nullptr) return;
  setenv("OMP_WAIT_POLICY", "PASSIVE", /*overwrite=*/1);
  execv("/proc/self/exe", argv);
  std::fprintf(stderr,
               "warning: could not re-run with OMP_WAIT_POLICY=PASSIVE (%s); training on more "
               "than one thread will be slower. Set it in the environment instead.\n",
               std::strerror(errno));
  unsetenv("OMP_WAIT_POLICY");
}

const char* OpenMpWaitPolicy() {
  const char* policy = std::getenv("OMP_WAIT_POLICY");
  return policy != nullptr ? policy : "default";
}

void UseCachingAllocator() {
  // Priority above the default CPU allocator's, so libtorch keeps this one.
  c10::SetCPUAllocator(&CachingCpuAllocator::Instance(), /*priority=*/10);
}

}  // namespace pn4d::train
