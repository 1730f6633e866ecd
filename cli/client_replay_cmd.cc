// pn4d replay: M simulated robots replaying Synth4D episodes (or a stream
// recording, or a ROS 2 bag) to pn4d-serve at R Hz (native PointFrame or ROS 2 PointCloud2), then
// the online accuracy against ground truth and the client-side latency, as a markdown table.
#include <iostream>

#include "cli/commands.h"
#include "clients/client_flags.h"
#include "clients/replay.h"

namespace pn4d::cli {
namespace {

struct ReplayArgs {
  clients::ClientFlags flags;
  clients::ReplayOptions opt;
  std::string format = "native";
  uint64_t seed = 0;
  int frames = 128;  // the episode length the shipped models were trained at
  int points = 1024;
};

Registration reg([](CLI::App& app) {
  auto a = std::make_shared<ReplayArgs>();
  CLI::App* cmd = app.add_subcommand(
      "replay", "Replay Synth4D episodes to pn4d-serve as M robots at R Hz; report accuracy");
  clients::AddClientFlags(cmd, &a->flags);
  cmd->add_option("--robots", a->opt.robots, "Simulated robots (streams)")
      ->check(CLI::Range(1, 10000))
      ->capture_default_str();
  cmd->add_option("--rate", a->opt.rate_hz, "Frames per second per robot")
      ->check(CLI::Range(0.01, 10000.0))
      ->capture_default_str();
  cmd->add_option("--episodes", a->opt.episodes_per_robot, "Episodes per robot")
      ->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  cmd->add_option("--first-episode", a->opt.first_episode, "Synth4D index of the first episode")
      ->capture_default_str();
  cmd->add_option("--seed", a->seed, "Synth4D seed")->capture_default_str();
  cmd->add_option("--frames", a->frames,
                  "Frames per episode: the same scripts played in this many frames (the "
                  "shipped models were trained at 128; 64 plays them twice as fast)")
      ->check(CLI::Range(1, 1 << 20))
      ->capture_default_str();
  cmd->add_option("--points", a->points, "Points per frame")->capture_default_str();
  cmd->add_option("--format", a->format, "native or pointcloud2")
      ->check(CLI::IsMember({"native", "pointcloud2"}))
      ->capture_default_str();
  cmd->add_option("--topic", a->opt.cloud_topic,
                  "PointCloud2 ROS topic (the service needs --pointcloud2 <topic> "
                  "--frame-id-streams)")
      ->capture_default_str();
  cmd->add_option("--replicas", a->opt.replicas,
                  "Wait until this many pn4d-serve replicas have matched before sending (a "
                  "fleet: a stream's frames reach only its owner)")
      ->check(CLI::Range(1, 1000))
      ->capture_default_str();
  cmd->add_option("--stream-prefix", a->opt.stream_prefix, "Stream id prefix")
      ->capture_default_str();
  cmd->add_option("--recording", a->opt.recording,
                  "Replay a stream recording (.pn4drec, from `pn4d synth --out F.pn4drec`) "
                  "instead of generating Synth4D")
      ->check(CLI::ExistingFile);
  cmd->add_option("--bag", a->opt.bag,
                  "Replay a ROS 2 bag (rosbag2 sqlite3, e.g. from `pn4d synth --bag DIR`): robot i "
                  "replays its i-th PointCloud2 topic, scored against the bag's ground truth")
      ->check(CLI::ExistingPath);
  cmd->add_flag("--bag-topics", a->opt.bag_topics,
                "--bag: publish as the bag's robots did: each PointCloud2 topic on its own name "
                "with its recorded frame_id, one robot per topic (the service needs "
                "--pointcloud2 <each topic>; --robots and --stream-prefix are unused)");
  cmd->add_flag("--frame-id-streams", a->opt.stream_id_from_frame_id,
                "--bag-topics: the service takes stream ids from frame_id (its "
                "--frame-id-streams), not from the topic names");
  cmd->add_option("--speed", a->opt.speed,
                  "Pace a bag or recording by its timestamps, this many times faster (1 = as "
                  "recorded; default for --bag) instead of at --rate")
      ->check(CLI::Range(0.001, 100000.0));
  cmd->callback([a]() {
    if ((a->opt.bag_topics || a->opt.stream_id_from_frame_id) && a->opt.bag.empty()) {
      std::cerr << "pn4d replay: --bag-topics and --frame-id-streams need --bag\n";
      SetExitCode(2);
      return;
    }
    if (!a->opt.bag.empty() && a->opt.speed == 0) a->opt.speed = 1;
    a->opt.format = a->format == "native" ? clients::ReplayFormat::kNative
                                          : clients::ReplayFormat::kPointCloud2;
    a->opt.synth.seed = a->seed;
    a->opt.synth.frames = a->frames;
    a->opt.synth.points = a->points;
    std::unique_ptr<clients::Client> client;
    clients::ClientOptions options = a->flags.ToOptions("pn4d-replay");
    // Synth4D frames have --points each; a bag's or a store's are not known.
    if (a->opt.bag.empty() && a->opt.recording.empty() &&
        a->opt.format == clients::ReplayFormat::kNative) {
      options.max_frame_points = a->points;
    }
    Status st = clients::Client::Create(options, &client);
    clients::ReplayReport report;
    if (st.ok()) {
      if (!a->opt.bag.empty() || !a->opt.recording.empty()) {
        std::cerr << "replaying "
                  << (a->opt.bag_topics ? std::string("each topic")
                                        : std::to_string(a->opt.robots) + " robots")
                  << " from " << (a->opt.bag.empty() ? a->opt.recording : a->opt.bag);
        if (a->opt.speed > 0) {
          std::cerr << " at " << a->opt.speed << "x the recorded rate\n";
        } else {
          std::cerr << " at " << a->opt.rate_hz << " Hz\n";
        }
      } else {
        std::cerr << "replaying " << a->opt.robots << " robots x " << a->opt.episodes_per_robot
                  << " episodes at " << a->opt.rate_hz << " Hz\n";
      }
      st = clients::RunReplay(
          client.get(), a->opt,
          [](int64_t sent, int64_t labels) {
            std::cerr << "  sent " << sent << " frames, " << labels << " labels back\n";
          },
          &report);
    }
    if (!st.ok()) {
      std::cerr << "pn4d replay: " << st.ToString() << "\n";
      SetExitCode(1);
      return;
    }
    std::cout << report.ToMarkdown();
    std::cout << "\n"
              << report.total.frames_sent << " frames in " << report.seconds << " s, "
              << report.total.labels << " answered\n";
    SetExitCode(report.total.labels == report.total.frames_sent ? 0 : 3);
  });
});

}  // namespace
}  // namespace pn4d::cli
