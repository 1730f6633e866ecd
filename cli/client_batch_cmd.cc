// pn4d batch: asks pn4d-serve's offline (bidirectional) endpoint to label a
// whole sequence — a generated Synth4D episode sent inline, a seq range of a
// live stream's retained history, or (--from-store) a seq or source-stamp
// range of any length of a stream in the service's recording store — and
// prints the refined labels and, for Synth4D, the metrics against ground
// truth. Replies come in chunks; their progress goes to stderr. With --bag it
// relabels a ROS 2 bag here, without the service (cli/bag_batch.h).
#include <cstdio>
#include <iostream>

#include "cli/bag_batch.h"
#include "cli/commands.h"
#include "clients/client_flags.h"
#include "common/data_path.h"
#include "datasets/metrics.h"
#include "datasets/synth4d.h"

namespace pn4d::cli {
namespace {

struct BatchArgs {
  clients::ClientFlags flags;
  int64_t episode = -1;
  uint64_t seed = 0;
  int frames = 64;
  int points = 1024;
  std::string stream;
  uint64_t first = 0, last = 0;
  bool from_store = false;
  int64_t first_stamp = 0, last_stamp = 0;
  bool by_stamp = false;
  uint32_t chunk_frames = 0;
  int timeout_ms = 60000;
  BagBatchOptions bag;
  std::string model;
};

// The --bag mode: the offline model over every PointCloud2 topic of a bag,
// a markdown table per topic and the metrics where the bag has ground truth.
int RunBag(const BatchArgs& a) {
  const std::string path =
      a.model.empty() ? FindDataFile("models/synth4d_small_offline.pn4d") : a.model;
  if (path.empty()) {
    std::cerr << "pn4d batch: no --model given and no shipped model "
                 "models/synth4d_small_offline.pn4d on the data path ("
              << DescribeDataSearchPath() << ")\n";
    return 2;
  }
  std::unique_ptr<Model> model;
  Status st = Model::Load(path, &model);
  if (!st.ok()) {
    std::cerr << "pn4d batch: --model " << path << ": " << st.ToString() << "\n";
    return 2;
  }
  std::vector<TopicBatchResult> results;
  st = RelabelBag(
      *model, a.bag,
      [](int64_t frames) { std::fprintf(stderr, "\r  %lld frames labelled", (long long)frames); },
      &results);
  std::fprintf(stderr, "\n");
  if (!st.ok()) {
    std::cerr << "pn4d batch: " << st.ToString() << "\n";
    return 1;
  }
  datasets::Evaluator eval;
  bool any_truth = false;
  std::cout << "| topic | frames | windows | seconds | frames/s | accuracy |\n"
            << "|---|---:|---:|---:|---:|---:|\n";
  for (const TopicBatchResult& r : results) {
    std::vector<int> pred, truth;
    for (size_t i = 0; i < r.labels.size(); ++i) {
      if (r.truth[i] < 0 || r.labels[i] < 0) continue;
      pred.push_back(r.labels[i]);
      truth.push_back(r.truth[i]);
    }
    int64_t correct = 0;
    for (size_t i = 0; i < pred.size(); ++i) correct += pred[i] == truth[i];
    if (!pred.empty() && eval.AddSequence(pred, truth).ok()) {
      any_truth = true;
      if (r.clip_truth >= 0) eval.AddClip(r.clip_label, r.clip_truth);
    }
    char accuracy[32] = "-";
    if (!pred.empty())
      std::snprintf(accuracy, sizeof(accuracy), "%.1f%%", 100.0 * correct / pred.size());
    char line[512];
    std::snprintf(line, sizeof(line), "| %s | %lld | %lld | %.2f | %.0f | %s |\n", r.topic.c_str(),
                  (long long)r.frames, (long long)r.windows, r.seconds,
                  r.seconds > 0 ? r.frames / r.seconds : 0.0, accuracy);
    std::cout << line;
  }
  if (any_truth) std::cout << "\n" << eval.Report().ToMarkdown();
  if (!a.bag.out.empty()) std::cerr << "pn4d batch: labels written to " << a.bag.out << "\n";
  return 0;
}

std::string Runs(const std::vector<int>& labels) {
  std::string out;
  for (size_t i = 0; i < labels.size();) {
    size_t j = i;
    while (j < labels.size() && labels[j] == labels[i]) ++j;
    if (!out.empty()) out += ", ";
    out += std::to_string(labels[i]) + " x" + std::to_string(j - i);
    i = j;
  }
  return out;
}

Registration reg([](CLI::App& app) {
  auto a = std::make_shared<BatchArgs>();
  CLI::App* cmd = app.add_subcommand(
      "batch",
      "Label a whole sequence with pn4d-serve's offline model (Synth4D or a stream range), or "
      "relabel a ROS 2 bag offline (--bag)");
  clients::AddClientFlags(cmd, &a->flags);
  cmd->add_option("--synth4d-episode", a->episode,
                  "Generate this Synth4D episode and send it inline");
  cmd->add_option("--seed", a->seed, "Synth4D seed")->capture_default_str();
  cmd->add_option("--frames", a->frames, "Synth4D frames per episode")->capture_default_str();
  cmd->add_option("--points", a->points, "Synth4D points per frame")->capture_default_str();
  cmd->add_option("--stream", a->stream, "Live stream whose retained history to label");
  cmd->add_option("--first-seq", a->first, "First seq of the range")->capture_default_str();
  cmd->add_option("--last-seq", a->last, "Last seq of the range")->capture_default_str();
  cmd->add_flag("--from-store", a->from_store,
                "--stream: label the range from the service's recording store (any length) "
                "instead of its retained history");
  auto* first_stamp =
      cmd->add_option("--first-stamp-ns", a->first_stamp,
                      "--from-store: first source stamp of the range (ns), instead of seqs");
  auto* last_stamp = cmd->add_option("--last-stamp-ns", a->last_stamp,
                                     "--from-store: last source stamp of the range (ns)");
  first_stamp->needs(last_stamp);
  last_stamp->needs(first_stamp);
  cmd->add_option("--chunk-frames", a->chunk_frames,
                  "Labels per reply chunk (0: the service's batch.chunk_frames)")
      ->capture_default_str();
  cmd->add_option("--timeout-ms", a->timeout_ms, "Wait this long for each reply chunk")
      ->capture_default_str();
  cmd->add_option("--bag", a->bag.bag,
                  "Relabel this ROS 2 bag (rosbag2 sqlite3 directory or .db3) here, without the "
                  "service: every PointCloud2 topic is one stream");
  cmd->add_option("--model", a->model,
                  "--bag: the offline model (default models/synth4d_small_offline.pn4d)");
  cmd->add_option("--topic", a->bag.topics, "--bag: label only these PointCloud2 topics");
  cmd->add_option("--window", a->bag.window.window,
                  "--bag: frames in one offline pass; longer sequences go in overlapping windows")
      ->check(CLI::Range(1, 1 << 20))
      ->capture_default_str();
  cmd->add_option("--overlap", a->bag.window.overlap,
                  "--bag: frames shared by consecutive windows (even, < --window)")
      ->capture_default_str();
  cmd->add_option("--labels-out", a->bag.out,
                  "--bag: write the labels to this new bag (pn4d_msgs/msg/FrameLabels on "
                  "<topic>/labels)");
  cmd->add_option_function<std::string>(
         "--step-rate", [a](const std::string& v) { a->bag.rate_aware = v == "model"; },
         "--bag: model: step at the model's training rate, read from the clouds' stamps, the "
         "frames between interpolated (default); every-frame: step every frame")
      ->check(CLI::IsMember({"model", "every-frame"}));
  cmd->add_option("--threads", a->bag.window.run.threads, "--bag: threads in the model")
      ->check(CLI::Range(1, 256))
      ->capture_default_str();
  cmd->callback([a, first_stamp]() {
    auto fail = [](const std::string& m, int code) {
      std::cerr << "pn4d batch: " << m << "\n";
      SetExitCode(code);
    };
    if ((a->episode >= 0) + !a->stream.empty() + !a->bag.bag.empty() != 1) {
      return fail("give exactly one of --synth4d-episode, --stream and --bag", 2);
    }
    if (!a->bag.bag.empty()) return SetExitCode(RunBag(*a));
    a->by_stamp = first_stamp->count() > 0;
    if ((a->from_store || a->by_stamp) && a->stream.empty()) {
      return fail("--from-store and --first-stamp-ns/--last-stamp-ns need --stream", 2);
    }
    if (a->by_stamp && !a->from_store) {
      return fail("a source-stamp range (--first-stamp-ns) is for --from-store requests", 2);
    }
    msg::BatchRequest req;
    datasets::Episode ep;
    if (a->episode >= 0) {
      datasets::Synth4DConfig sc;
      sc.seed = a->seed;
      sc.frames = a->frames;
      sc.points = a->points;
      std::unique_ptr<datasets::Synth4D> synth;
      Status st = datasets::Synth4D::Create(sc, &synth);
      if (st.ok()) st = synth->Generate(a->episode, &ep);
      if (!st.ok()) return fail(st.ToString(), 1);
      for (int t = 0; t < ep.num_frames(); ++t) {
        msg::BatchFrame f;
        f.seq(static_cast<uint64_t>(t));
        f.xyz().assign(ep.frames[t].data(), ep.frames[t].data() + ep.frames[t].size());
        req.frames().push_back(std::move(f));
      }
    } else {
      req.stream_id(a->stream);
      req.first_seq(a->first);
      req.last_seq(a->last);
      if (a->from_store) {
        req.source(msg::BATCH_SOURCE_STORE);
        req.range(a->by_stamp ? msg::BATCH_RANGE_STAMP : msg::BATCH_RANGE_SEQ);
        req.first_stamp_ns(a->first_stamp);
        req.last_stamp_ns(a->last_stamp);
      }
    }
    req.chunk_frames(a->chunk_frames);
    std::unique_ptr<clients::Client> client;
    clients::ClientOptions options = a->flags.ToOptions("pn4d-batch");
    options.publish_frames = false;  // an operator tool: no frames
    Status st = clients::Client::Create(options, &client);
    msg::BatchReply reply;
    std::vector<int> labels;
    uint32_t chunks = 0;
    if (st.ok()) {
      st = client->BatchChunks(std::move(req), a->timeout_ms, [&](const msg::BatchReply& c) {
        for (const auto& f : c.frames()) labels.push_back(f.action_label());
        ++chunks;
        if (c.final_chunk()) reply = c;
        if (c.frames_total() > 0) {
          std::fprintf(stderr, "\r  %llu / %llu frames labelled",
                       static_cast<unsigned long long>(c.frames_done()),
                       static_cast<unsigned long long>(c.frames_total()));
        }
      });
      std::fprintf(stderr, "\n");
    }
    if (!st.ok()) return fail(st.ToString(), 1);
    if (reply.status() != msg::BATCH_OK) {
      return fail("service answered status " + std::to_string(reply.status()) + ": " +
                      reply.status_detail(),
                  1);
    }
    std::cout << "request " << reply.request_id() << ": " << labels.size() << " frames in "
              << reply.compute_ns() / 1e6 << " ms, " << chunks << " reply chunks\n";
    if (!reply.status_detail().empty()) std::cout << "note: " << reply.status_detail() << "\n";
    std::cout << "clip: "
              << (reply.clip_name().empty() ? std::to_string(reply.clip_label())
                                            : reply.clip_name())
              << " (" << reply.clip_confidence() << ")\n"
              << "labels: " << Runs(labels) << "\n";
    if (!ep.action_labels.empty() && ep.action_labels.size() == labels.size()) {
      datasets::Evaluator eval;
      if (eval.AddSequence(labels, ep.action_labels).ok()) {
        if (ep.clip_label >= 0) eval.AddClip(reply.clip_label(), ep.clip_label);
        std::cout << "\n" << eval.Report().ToMarkdown();
      }
    }
  });
});

}  // namespace
}  // namespace pn4d::cli
