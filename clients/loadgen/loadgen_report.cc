#include "clients/loadgen/loadgen_report.h"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "common/format.h"

namespace pn4d::clients {
namespace {

double Ms(int64_t ns) { return 1e-6 * static_cast<double>(ns); }

const double kQuantiles[] = {0.5, 0.9, 0.99, 0.999};
const char* kQuantileNames[] = {"p50", "p90", "p99", "p99_9"};

std::string HistogramJson(const LatencyHistogram& h) {
  std::ostringstream o;
  o << "{\"samples\": " << h.count();
  for (int q = 0; q < 4; ++q) {
    o << ", \"" << kQuantileNames[q]
      << "_ms\": " << FormatNumber("%.4f", Ms(h.ValueAtQuantile(kQuantiles[q])));
  }
  o << ", \"max_ms\": " << FormatNumber("%.4f", Ms(h.max()))
    << ", \"mean_ms\": " << FormatNumber("%.4f", 1e-6 * h.mean()) << "}";
  return o.str();
}

}  // namespace

std::string WarmupLine(const StepResult& w) {
  const LatencyHistogram& e = w.stages[kEndToEnd];
  std::ostringstream o;
  o << "Warm-up (not in the steps below): " << w.streams << " streams x "
    << FormatNumber("%.1f", w.rate_hz) << " Hz for " << FormatNumber("%.1f", w.duration_s)
    << " s, sent " << w.sent << ", labelled " << w.labelled << ", lost " << w.lost << ", dropped "
    << w.dropped_total() << "; end-to-end p50 " << FormatNumber("%.2f", Ms(e.ValueAtQuantile(0.5)))
    << " ms, p99 " << FormatNumber("%.2f", Ms(e.ValueAtQuantile(0.99))) << " ms, max "
    << FormatNumber("%.2f", Ms(e.max())) << " ms";
  return o.str();
}

std::string StepsMarkdown(const std::vector<StepResult>& steps) {
  std::ostringstream o;
  o << "| streams | Hz/stream | offered fps | sent fps | labelled fps | sent | labelled | "
       "dropped | refused | lost | p50 ms | p90 ms | p99 ms | p99.9 ms | max ms |\n"
    << "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n";
  for (const StepResult& r : steps) {
    const LatencyHistogram& e = r.stages[kEndToEnd];
    o << "| " << r.streams << " | " << FormatNumber("%.1f", r.rate_hz) << " | "
      << FormatNumber("%.0f", r.offered_hz) << " | " << FormatNumber("%.0f", r.achieved_send_hz)
      << " | " << FormatNumber("%.0f", r.throughput_hz) << " | " << r.sent << " | " << r.labelled
      << " | " << (r.dropped_queue_full + r.dropped_duplicate + r.dropped_shutdown) << " | "
      << r.refused_total() << " | " << r.lost << " | "
      << FormatNumber("%.2f", Ms(e.ValueAtQuantile(0.5))) << " | "
      << FormatNumber("%.2f", Ms(e.ValueAtQuantile(0.9))) << " | "
      << FormatNumber("%.2f", Ms(e.ValueAtQuantile(0.99))) << " | "
      << FormatNumber("%.2f", Ms(e.ValueAtQuantile(0.999))) << " | "
      << FormatNumber("%.2f", Ms(e.max())) << " |\n";
  }
  return o.str();
}

std::string StagesMarkdown(const StepResult& r) {
  std::ostringstream o;
  o << "| stage | samples | p50 ms | p90 ms | p99 ms | p99.9 ms | max ms |\n"
    << "|---|---:|---:|---:|---:|---:|---:|\n";
  for (int s = 0; s < kNumStages; ++s) {
    const LatencyHistogram& h = r.stages[s];
    o << "| " << LoadStageName(s) << " | " << h.count();
    for (double q : kQuantiles) o << " | " << FormatNumber("%.3f", Ms(h.ValueAtQuantile(q)));
    o << " | " << FormatNumber("%.3f", Ms(h.max())) << " |\n";
  }
  const TailAttribution& t = r.tail;
  if (t.frames > 0) {
    o << "\nThe slowest 1% (" << t.frames
      << " frames, non_compute >= " << FormatNumber("%.3f", Ms(t.non_compute_min_ns))
      << " ms), mean ms and the part each was"
      << " largest in:";
    for (int p = 0; p < kNumTailParts; ++p) {
      o << (p ? ";" : "") << " " << TailPartName(p) << " "
        << FormatNumber("%.3f", 1e-6 * t.mean_ns[static_cast<size_t>(p)]) << " ("
        << t.largest[static_cast<size_t>(p)] << ")";
    }
    o << "\n";
  }
  if (r.telemetry_reports > 0) {
    o << "\nService telemetry (" << r.telemetry_reports << " reports): label DDS write p50 "
      << FormatNumber("%.1f", r.service_label_write_p50_us) << " us, worst window p99 "
      << FormatNumber("%.1f", r.service_label_write_p99_us) << " us; DDS samples lost "
      << r.service_dds_samples_lost << "\n";
  }
  return o.str();
}

std::string ReportJson(const LoadRunInfo& info, const RampResult& run) {
  std::ostringstream o;
  o << "{\n  \"command\": " << JsonString(info.command)
    << ",\n  \"date_utc\": " << JsonString(info.date_utc)
    << ",\n  \"host\": " << JsonString(info.host) << ",\n  \"format\": " << JsonString(info.format)
    << ",\n  \"source\": " << JsonString(info.source)
    << ",\n  \"mean_points\": " << FormatNumber("%.1f", info.mean_points)
    << ",\n  \"step_duration_s\": " << info.duration_s
    << ",\n  \"ramp\": " << (info.ramp ? "true" : "false");
  if (info.warmup) {
    const StepResult& w = *info.warmup;
    o << ",\n  \"warmup\": {\"duration_s\": " << FormatNumber("%.3f", w.duration_s)
      << ", \"sent\": " << w.sent << ", \"labelled\": " << w.labelled << ", \"lost\": " << w.lost
      << ", \"dropped\": " << w.dropped_total()
      << ", \"end_to_end\": " << HistogramJson(w.stages[kEndToEnd]) << "}";
  }
  if (info.ramp) {
    o << ",\n  \"p99_target_ms\": " << info.p99_target_ms
      << ",\n  \"capacity_fps\": " << FormatNumber("%.2f", run.capacity_hz)
      << ",\n  \"capacity_step\": " << run.capacity_step;
  }
  o << ",\n  \"steps\": [";
  for (size_t i = 0; i < run.steps.size(); ++i) {
    const StepResult& r = run.steps[i];
    o << (i ? ",\n" : "\n") << "    {\"streams\": " << r.streams
      << ", \"rate_hz\": " << FormatNumber("%.3f", r.rate_hz)
      << ", \"offered_fps\": " << FormatNumber("%.2f", r.offered_hz)
      << ", \"sent_fps\": " << FormatNumber("%.2f", r.achieved_send_hz)
      << ", \"labelled_fps\": " << FormatNumber("%.2f", r.throughput_hz)
      << ", \"duration_s\": " << FormatNumber("%.3f", r.duration_s)
      << ",\n     \"sent\": " << r.sent << ", \"labelled\": " << r.labelled
      << ", \"dropped_queue_full\": " << r.dropped_queue_full
      << ", \"dropped_duplicate\": " << r.dropped_duplicate
      << ", \"dropped_shutdown\": " << r.dropped_shutdown << ", \"refused\": {";
    bool first = true;
    for (const auto& [name, n] : r.refused) {
      o << (first ? "" : ", ") << JsonString(name) << ": " << n;
      first = false;
    }
    o << "}, \"lost\": " << r.lost << ", \"seq_gaps\": " << r.seq_gaps
      << ", \"flush_frames\": " << r.flush_frames
      << ", \"send_late_max_ms\": " << FormatNumber("%.3f", Ms(r.send_late_max_ns))
      << ", \"streams_with_labels\": " << r.streams_with_labels
      << ",\n     \"telemetry_reports\": " << r.telemetry_reports
      << ", \"service_label_write_p50_us\": " << FormatNumber("%.2f", r.service_label_write_p50_us)
      << ", \"service_label_write_p99_us\": " << FormatNumber("%.2f", r.service_label_write_p99_us)
      << ", \"service_dds_samples_lost\": " << r.service_dds_samples_lost
      << ",\n     \"latency\": {";
    for (int s = 0; s < kNumStages; ++s) {
      o << (s ? ",\n       " : "\n       ") << JsonString(LoadStageName(s)) << ": "
        << HistogramJson(r.stages[s]);
    }
    o << "},\n     \"tail\": {\"frames\": " << r.tail.frames
      << ", \"non_compute_min_ms\": " << FormatNumber("%.3f", Ms(r.tail.non_compute_min_ns));
    for (int p = 0; p < kNumTailParts; ++p) {
      o << ", " << JsonString(std::string(TailPartName(p)) + "_mean_ms") << ": "
        << FormatNumber("%.3f", 1e-6 * r.tail.mean_ns[static_cast<size_t>(p)]) << ", "
        << JsonString(std::string(TailPartName(p)) + "_largest") << ": "
        << r.tail.largest[static_cast<size_t>(p)];
    }
    o << "},\n     \"per_stream\": [";
    for (size_t k = 0; k < r.per_stream.size(); ++k) {
      const StreamCounts& c = r.per_stream[k];
      o << (k ? ", " : "") << "[" << c.sent << ", " << c.labelled << ", " << c.refused << ", "
        << c.dropped << "]";
    }
    o << "],\n     \"first_send_wall_ns\": " << r.first_send_wall_ns
      << ", \"last_send_wall_ns\": " << r.last_send_wall_ns;
    if (!r.windows.empty()) {
      o << ",\n     \"windows\": [";
      for (size_t k = 0; k < r.windows.size(); ++k) {
        const LatencyWindow& w = r.windows[k];
        o << (k ? ",\n       " : "\n       ") << "{\"start_wall_ns\": " << w.start_wall_ns
          << ", \"labelled\": " << w.labelled
          << ", \"p50_ms\": " << FormatNumber("%.3f", Ms(w.p50_ns))
          << ", \"p99_ms\": " << FormatNumber("%.3f", Ms(w.p99_ns))
          << ", \"max_ms\": " << FormatNumber("%.3f", Ms(w.max_ns)) << "}";
      }
      o << "]";
    }
    o << "}";
  }
  o << "\n  ],\n  \"per_stream_columns\": [\"sent\", \"labelled\", \"refused\", \"dropped\"]\n}\n";
  return o.str();
}

Status WritePlots(const std::string& dir, const RampResult& run) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return Status::IoError("loadgen plots: cannot create " + dir + ": " + ec.message());
  if (run.steps.empty()) return Status::InvalidArgument("loadgen plots: no steps to plot");
  const bool load_plot = run.steps.size() >= 2;
  {
    // One CDF block per step, addressed by gnuplot `index`.
    std::ofstream cdf(dir + "/latency_cdf.dat");
    for (size_t i = 0; i < run.steps.size(); ++i) {
      cdf << "# step " << i << " offered " << run.steps[i].offered_hz << " fps\n";
      for (const auto& [v, f] : run.steps[i].stages[kEndToEnd].Cdf()) {
        cdf << Ms(v) << " " << f << "\n";
      }
      cdf << "\n\n";
    }
    if (!cdf) return Status::IoError("loadgen plots: cannot write " + dir + "/latency_cdf.dat");
  }
  if (load_plot) {
    std::ofstream load(dir + "/load.dat");
    load << "# offered_fps p50_ms p99_ms dropped lost labelled_fps\n";
    // By offered load: a refined ramp runs its last steps between earlier ones.
    std::vector<const StepResult*> by_load;
    for (const StepResult& r : run.steps) by_load.push_back(&r);
    std::stable_sort(by_load.begin(), by_load.end(), [](const StepResult* a, const StepResult* b) {
      return a->offered_hz < b->offered_hz;
    });
    for (const StepResult* step : by_load) {
      const StepResult& r = *step;
      const LatencyHistogram& e = r.stages[kEndToEnd];
      load << r.offered_hz << " " << Ms(e.ValueAtQuantile(0.5)) << " "
           << Ms(e.ValueAtQuantile(0.99)) << " " << r.dropped_total() << " " << r.lost << " "
           << r.throughput_hz << "\n";
    }
    if (!load) return Status::IoError("loadgen plots: cannot write " + dir + "/load.dat");
  }
  {
    std::ofstream gp(dir + "/plots.gp");
    gp << "set terminal pngcairo size 900,560\n"
       << "set grid\n"
       << "set output '" << dir << "/latency_cdf.png'\n"
       << "set title 'pn4d loadgen: end-to-end latency CDF'\n"
       << "set xlabel 'latency (ms, log)'\nset ylabel 'fraction of frames'\n"
       << "set logscale x\nset key bottom right\nset yrange [0:1]\n"
       << "plot ";
    for (size_t i = 0; i < run.steps.size(); ++i) {
      gp << (i ? ", " : "") << "'" << dir << "/latency_cdf.dat' index " << i
         << " with steps title '" << FormatNumber("%.0f", run.steps[i].offered_hz)
         << " frames/s offered'";
    }
    gp << "\n";
    if (load_plot) {
      gp << "set output '" << dir << "/load.png'\n"
         << "unset logscale x\nset logscale y\nset autoscale\nset key top left\n"
         << "set title 'pn4d loadgen: latency and drops against offered load'\n"
         << "set xlabel 'offered load (frames/s)'\nset ylabel 'end-to-end latency (ms, log)'\n"
         << "set y2label 'frames dropped + lost'\nset y2tics\nset ytics nomirror\n"
         << "plot '" << dir << "/load.dat' using 1:2 with linespoints title 'p50', '' using 1:3 "
         << "with linespoints title 'p99', '' using 1:($4+$5) axes x1y2 with impulses lw 4 "
         << "title 'dropped + lost'\n";
    }
  }
  const std::string cmd = "gnuplot '" + dir + "/plots.gp' 2>'" + dir + "/gnuplot.log'";
  if (std::system(cmd.c_str()) != 0) {
    return Status::IoError("loadgen plots: gnuplot failed (see " + dir + "/gnuplot.log)");
  }
  return Status::Ok();
}

}  // namespace pn4d::clients
