// A Google Benchmark reporter for pn4d's benchmarks: the usual console table
// as it runs, and the rows a markdown summary is made of (the median of the
// repetitions when there are several, else the single run). Each benchmark
// prints its own table from rows() in PrintTable. Single-threaded.
#pragma once

#include <benchmark/benchmark.h>

#include <vector>

namespace pn4d::bench {

class MedianTableReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    ConsoleReporter::ReportRuns(runs);
    for (const Run& r : runs) {
      const bool aggregate = r.run_type == Run::RT_Aggregate;
      if (aggregate && r.aggregate_name != "median") continue;
      if (!aggregate && r.repetitions > 1) continue;
      rows_.push_back(r);
    }
  }
  void Finalize() override {
    ConsoleReporter::Finalize();
    PrintTable(rows_);
  }

 protected:
  virtual void PrintTable(const std::vector<Run>& rows) = 0;

  // A user counter of a run, 0 when the run has none by that name.
  static double Counter(const Run& r, const char* name) {
    auto it = r.counters.find(name);
    return it == r.counters.end() ? 0.0 : static_cast<double>(it->second);
  }

 private:
  std::vector<Run> rows_;
};

}  // namespace pn4d::bench
