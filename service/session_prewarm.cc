#include "service/session_prewarm.h"

#include <sys/resource.h>

#include <chrono>
#include <vector>

namespace pn4d::service {

int64_t MinorPageFaults() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<int64_t>(u.ru_minflt);
}

PrewarmResult PrewarmSessionMemory(const Model& model, int sessions) {
  PrewarmResult r;
  if (sessions <= 0) return r;
  const auto t0 = std::chrono::steady_clock::now();
  const int64_t faults0 = MinorPageFaults();
  {
    // All alive at once: the first `sessions` streams are alive at once too.
    std::vector<OnlineSession> held;
    held.reserve(static_cast<size_t>(sessions));
    for (int i = 0; i < sessions; ++i) held.push_back(model.NewSession(static_cast<uint64_t>(i)));
  }
  r.sessions = sessions;
  r.page_faults = MinorPageFaults() - faults0;
  r.ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return r;
}

}  // namespace pn4d::service
