// pn4d-bench-assignment: what the balanced assignment costs per frame and
// per change (docs/design/fleet.md, "Balanced assignment"). Every frame
// pays AssignmentRank twice (the robots' writer-side filter, and the
// replica's own check); its baseline in the same run is RendezvousRank
// over the same replicas, which is what a frame pays without the balance.
// BalancedOverrides runs on the main loop once per settled change.
#include <benchmark/benchmark.h>

#include <string>
#include <vector>

#include "common/rendezvous.h"

namespace pn4d {
namespace {

std::vector<std::string> Ids(const std::string& prefix, int n) {
  std::vector<std::string> ids;
  for (int i = 0; i < n; ++i) ids.push_back(prefix + std::to_string(i));
  return ids;
}

// Args: replicas, streams.
void BM_RendezvousRank(benchmark::State& state) {
  const auto replicas = Ids("pn4d-serve-", static_cast<int>(state.range(0)));
  const auto streams = Ids("robot-", static_cast<int>(state.range(1)));
  size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(RendezvousRank(streams[i], replicas[0], replicas));
    i = i + 1 == streams.size() ? 0 : i + 1;
  }
}

void BM_AssignmentRankBalanced(benchmark::State& state) {
  const auto replicas = Ids("pn4d-serve-", static_cast<int>(state.range(0)));
  const auto streams = Ids("robot-", static_cast<int>(state.range(1)));
  std::vector<std::string> set = replicas;
  for (const auto& e : BalancedOverrides(replicas, streams)) set.push_back(e);
  state.counters["override_entries"] = static_cast<double>(set.size() - replicas.size());
  size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(AssignmentRank(streams[i], replicas[0], set));
    i = i + 1 == streams.size() ? 0 : i + 1;
  }
}

void BM_BalancedOverrides(benchmark::State& state) {
  const auto replicas = Ids("pn4d-serve-", static_cast<int>(state.range(0)));
  const auto streams = Ids("robot-", static_cast<int>(state.range(1)));
  for (auto _ : state) benchmark::DoNotOptimize(BalancedOverrides(replicas, streams));
}

void Points(benchmark::internal::Benchmark* b) {
  b->Args({3, 12})->Args({3, 64})->Args({8, 256})->Args({16, 1000});
}
BENCHMARK(BM_RendezvousRank)->Apply(Points);
BENCHMARK(BM_AssignmentRankBalanced)->Apply(Points);
BENCHMARK(BM_BalancedOverrides)->Apply(Points)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace pn4d

BENCHMARK_MAIN();
