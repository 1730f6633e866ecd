// The load generator's outputs: the markdown table printed on stdout, the
// JSON report, and the gnuplot PNGs (latency CDF; p50/p99 and drops against
// offered load). Pure functions of the results, plus file writing.
// Thread-safety: stateless; safe from any thread.
#pragma once

#include <string>
#include <vector>

#include "clients/loadgen/loadgen.h"

namespace pn4d::clients {

// What the run was, for the report's header.
struct LoadRunInfo {
  std::string command;
  std::string format;  // native | pointcloud2
  std::string source;  // synth4d | lidar
  double mean_points = 0;
  double duration_s = 0;
  std::string date_utc;
  std::string host;
  double p99_target_ms = 0;  // ramp only
  bool ramp = false;
  const StepResult* warmup = nullptr;  // --warmup-s: the step before the measured ones
};

// The warm-up step in one line: what it sent and labelled, its end-to-end
// p50, p99 and max, and its first labels (every stream's first frame
// builds a session).
std::string WarmupLine(const StepResult& warmup);

// One row per step: load, accounting, end-to-end percentiles.
std::string StepsMarkdown(const std::vector<StepResult>& steps);
// p50/p90/p99/p99.9/max of every stage of one step.
std::string StagesMarkdown(const StepResult& step);
std::string ReportJson(const LoadRunInfo& info, const RampResult& run);
// Writes <dir>/latency_cdf.{dat,png} and, with two or more steps,
// <dir>/load.{dat,png}, via the gnuplot script <dir>/plots.gp.
Status WritePlots(const std::string& dir, const RampResult& run);

}  // namespace pn4d::clients
