// pn4d-bench-failover: what a replication-1 failover costs in accuracy
// (docs/design/fleet.md, docs/performance.md). For every episode of a
// dataset, the engine runs the online model four ways over the same frames
// and scores the WINDOW frames that follow a failover at frame K:
//   uninterrupted  the reference: every frame stepped, no failover;
//   snapshot       the state as of the last snapshot before K (period P),
//                  the frames after it up to K + GAP never seen, then on;
//   fresh          a new session from K + GAP (no snapshot: history lost);
//   warm           replication 2: every frame stepped by the standby, which
//                  is the uninterrupted run (listed for the table).
// Prints frame accuracy against ground truth and agreement with the
// uninterrupted labels, over all episodes.
//   pn4d-bench-failover --model M.pn4d --data D.h5 [--at K] [--gap G]
//                       [--period P] [--window W]
#include <CLI/CLI.hpp>

#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "datasets/hoi4d_h5.h"
#include "engine/model.h"

namespace pn4d {
namespace {

struct Score {
  int64_t frames = 0, correct = 0, agree = 0;
  void Add(int label, int truth, int reference) {
    ++frames;
    correct += label == truth;
    agree += label == reference;
  }
  double accuracy() const { return frames ? 100.0 * correct / frames : 0; }
  double agreement() const { return frames ? 100.0 * agree / frames : 0; }
};

int Run(int argc, char** argv) {
  CLI::App app{"Accuracy of the frames after a fleet failover, against an uninterrupted run"};
  std::string model_path, data;
  int at = 64, gap = 10, period = 64, window = 128;
  app.add_option("--model", model_path, "Online model file")->required();
  app.add_option("--data", data, "HOI4D-layout HDF5 (pn4d synth)")->required();
  app.add_option("--at", at, "Frame index of the failover (the owner dies after it)")
      ->capture_default_str();
  app.add_option("--gap", gap, "Frames no replica sees: the lease at the sensor rate")
      ->capture_default_str();
  app.add_option("--period", period, "Snapshot period in frames (fleet.snapshot_every_frames)")
      ->capture_default_str();
  app.add_option("--window", window, "Frames scored after the takeover")->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  std::unique_ptr<Model> model;
  if (Status s = Model::Load(model_path, &model); !s.ok()) {
    std::fprintf(stderr, "pn4d-bench-failover: %s\n", s.ToString().c_str());
    return 1;
  }
  std::unique_ptr<datasets::Hoi4dReader> reader;
  if (Status s = datasets::Hoi4dReader::Open(data, &reader); !s.ok()) {
    std::fprintf(stderr, "pn4d-bench-failover: %s\n", s.ToString().c_str());
    return 1;
  }
  // The last snapshot before the failover: after frame index `snap` (the
  // frames 0..snap make a multiple of the period).
  const int snap = ((at + 1) / period) * period - 1;
  const int resume = at + 1 + gap;
  Score uninterrupted, snapshot, fresh;
  int64_t episodes = 0;
  for (int64_t e = 0; e < reader->num_episodes(); ++e) {
    datasets::Episode ep;
    if (Status s = reader->Read(e, &ep); !s.ok()) {
      std::fprintf(stderr, "pn4d-bench-failover: %s\n", s.ToString().c_str());
      return 1;
    }
    if (ep.num_frames() < resume + window) {
      std::fprintf(stderr,
                   "pn4d-bench-failover: episode %lld has %d frames, expected at least %d "
                   "(--at + 1 + --gap + --window)\n",
                   static_cast<long long>(ep.id), ep.num_frames(), resume + window);
      return 1;
    }
    auto step = [&](OnlineSession* s, int k) {
      FrameOutput out;
      const PointCloud& f = ep.frames[static_cast<size_t>(k)];
      Status st = model->Step(s, f.data(), static_cast<int>(f.rows()), StepRequest{}, {1}, &out);
      if (!st.ok()) {
        std::fprintf(stderr, "pn4d-bench-failover: %s\n", st.ToString().c_str());
        std::exit(1);
      }
      return out.action_label;
    };
    const uint64_t seed = static_cast<uint64_t>(ep.id);
    OnlineSession full = model->NewSession(seed);
    std::string saved;
    std::vector<int> reference(static_cast<size_t>(ep.num_frames()));
    for (int k = 0; k < ep.num_frames(); ++k) {
      reference[static_cast<size_t>(k)] = step(&full, k);
      if (k == snap) saved = full.Serialize();
    }
    OnlineSession restored = model->NewSession(seed);
    if (snap >= 0) {
      if (Status st = restored.Deserialize(saved); !st.ok()) {
        std::fprintf(stderr, "pn4d-bench-failover: %s\n", st.ToString().c_str());
        return 1;
      }
    }
    OnlineSession cold = model->NewSession(seed);
    for (int k = resume; k < resume + window; ++k) {
      const int truth = ep.action_labels[static_cast<size_t>(k)];
      const int ref = reference[static_cast<size_t>(k)];
      uninterrupted.Add(ref, truth, ref);
      snapshot.Add(step(&restored, k), truth, ref);
      fresh.Add(step(&cold, k), truth, ref);
    }
    ++episodes;
  }
  std::printf(
      "%lld episodes; failover after frame %d, snapshot after frame %d (period %d), %d frames "
      "unseen, %d frames scored from frame %d\n\n",
      static_cast<long long>(episodes), at, snap, period, resume - snap - 1, window, resume);
  std::printf("| after the failover | frame accuracy %% | agreement with uninterrupted %% |\n");
  std::printf("|---|---:|---:|\n");
  std::printf("| uninterrupted (and replication 2, warm) | %.2f | 100.00 |\n",
              uninterrupted.accuracy());
  std::printf("| replication 1, from the snapshot | %.2f | %.2f |\n", snapshot.accuracy(),
              snapshot.agreement());
  std::printf("| replication 1, no snapshot (fresh) | %.2f | %.2f |\n", fresh.accuracy(),
              fresh.agreement());
  return 0;
}

}  // namespace
}  // namespace pn4d

int main(int argc, char** argv) { return pn4d::Run(argc, argv); }
