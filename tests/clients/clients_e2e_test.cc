// The client tools as an operator runs them: a real pn4d-serve, then real
// `pn4d replay`, `pn4d monitor` and `pn4d batch` processes against it, all
// inside this test's private network namespace.
#include <gtest/gtest.h>
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include "tests/service/serve_process.h"
#include "tests/service/test_model.h"

namespace pn4d::clients {
namespace {

using service::testing::ReadFile;
using service::testing::RunToExit;

TEST(ClientsE2E, ReplayMonitorAndBatchAgainstTheRealService) {
  const std::string dir = ::testing::TempDir();
  const std::string online = service::testing::WriteRandomModel("tiny", false, 5);
  const std::string offline = service::testing::WriteRandomModel("tiny", true, 5);
  const int domain = service::testing::TestDomain() + 2;
  const std::string profiles = service::testing::ProfilesFile();
  // The streams of the first replays must outlive every later step: the
  // monitor lists them and the range request reads robot-1's history. With
  // the default 10 s idle timeout a loaded machine (ctest -j, slow process
  // starts and discovery) can evict them first; eviction has its own test.
  service::testing::ServeProcess serve(
      {"--model", online, "--offline-model", offline, "--domain", std::to_string(domain),
       "--dds-profiles", profiles, "--dds-profile", "pn4d_shm", "--telemetry-period-ms", "200",
       "--pointcloud2", "pn4d/points", "--frame-id-streams", "--idle-timeout-ms", "600000"},
      dir + "/clients_serve.log");
  const std::vector<std::string> dds = {"--domain", std::to_string(domain), "--dds-profiles",
                                        profiles,   "--dds-profile",        "pn4d_shm"};
  auto cli = [&](std::vector<std::string> args, const std::string& log) {
    std::vector<std::string> argv = {PN4D_CLI_BIN};
    argv.insert(argv.end(), args.begin(), args.end());
    argv.insert(argv.end(), dds.begin(), dds.end());
    return RunToExit(argv, dir + "/" + log, 60000);
  };

  // Exit 0 only when every frame sent got its label back.
  EXPECT_EQ(cli({"replay", "--robots", "3", "--rate", "40", "--frames", "12", "--points", "256"},
                "replay_native.log"),
            0)
      << ReadFile(dir + "/replay_native.log") << serve.Log();
  const std::string native = ReadFile(dir + "/replay_native.log");
  EXPECT_NE(native.find("| total | 36 | 36 |"), std::string::npos) << native;

  EXPECT_EQ(cli({"replay", "--robots", "2", "--rate", "40", "--frames", "12", "--points", "256",
                 "--format", "pointcloud2", "--stream-prefix", "lidar-"},
                "replay_cloud.log"),
            0)
      << ReadFile(dir + "/replay_cloud.log") << serve.Log();
  EXPECT_NE(ReadFile(dir + "/replay_cloud.log").find("| total | 24 | 24 |"), std::string::npos);

  // A stream recording, replayed by two robots.
  const std::string rec = dir + "/replay.pn4drec";
  ASSERT_EQ(RunToExit({PN4D_CLI_BIN, "synth", "--out", rec, "--episodes", "2", "--frames", "10",
                       "--points", "256"},
                      dir + "/synth.log", 60000),
            0)
      << ReadFile(dir + "/synth.log");
  EXPECT_EQ(cli({"replay", "--recording", rec, "--robots", "2", "--rate", "40", "--stream-prefix",
                 "rec-"},
                "replay_rec.log"),
            0)
      << ReadFile(dir + "/replay_rec.log");
  EXPECT_NE(ReadFile(dir + "/replay_rec.log").find("| rec-1 |"), std::string::npos);

  // A ROS 2 bag of the same episodes as a direct replay: the same frames to
  // the same stream ids (the second run's seq going back resets the
  // sessions), so the same labels and the same accuracy, row for row.
  const std::string bag = dir + "/replay_bag_" + std::to_string(::getpid());
  std::filesystem::remove_all(bag);
  ASSERT_EQ(RunToExit({PN4D_CLI_BIN, "synth", "--bag", bag, "--episodes", "2", "--frames", "12",
                       "--points", "256"},
                      dir + "/synth_bag.log", 60000),
            0)
      << ReadFile(dir + "/synth_bag.log");
  EXPECT_EQ(cli({"replay", "--robots", "2", "--rate", "40", "--frames", "12", "--points", "256",
                 "--stream-prefix", "same-"},
                "replay_direct.log"),
            0)
      << ReadFile(dir + "/replay_direct.log");
  EXPECT_EQ(
      cli({"replay", "--bag", bag, "--robots", "2", "--speed", "3", "--stream-prefix", "same-"},
          "replay_bag.log"),
      0)
      << ReadFile(dir + "/replay_bag.log");
  // "| stream | sent | labelled | dropped | refused | accuracy % |": the
  // first six columns of every row.
  auto accuracy_rows = [](const std::string& log) {
    std::vector<std::string> rows;
    std::istringstream in(log);
    for (std::string line; std::getline(in, line);) {
      if (line.rfind("| same-", 0) != 0 && line.rfind("| total", 0) != 0) continue;
      size_t at = 0;
      for (int bar = 0; bar < 6 && at != std::string::npos; ++bar) at = line.find('|', at + 1);
      rows.push_back(line.substr(0, at));
    }
    return rows;
  };
  const auto direct_rows = accuracy_rows(ReadFile(dir + "/replay_direct.log"));
  EXPECT_EQ(direct_rows.size(), 3u) << ReadFile(dir + "/replay_direct.log");
  EXPECT_EQ(accuracy_rows(ReadFile(dir + "/replay_bag.log")), direct_rows)
      << ReadFile(dir + "/replay_bag.log");

  // The same bag as its robots published it: each topic on its own name,
  // to a service that subscribes those topics and names the streams after
  // them. Same frames, so the same accuracy, row for row.
  {
    const int bag_domain = domain + 1;
    service::testing::ServeProcess by_topic(
        {"--model", online, "--domain", std::to_string(bag_domain), "--dds-profiles", profiles,
         "--dds-profile", "pn4d_shm", "--pointcloud2", "synth4d_0/points", "--pointcloud2",
         "synth4d_1/points"},
        dir + "/clients_serve_topics.log");
    std::vector<std::string> argv = {PN4D_CLI_BIN,
                                     "replay",
                                     "--bag",
                                     bag,
                                     "--bag-topics",
                                     "--speed",
                                     "3",
                                     "--domain",
                                     std::to_string(bag_domain),
                                     "--dds-profiles",
                                     profiles,
                                     "--dds-profile",
                                     "pn4d_shm"};
    ASSERT_EQ(RunToExit(argv, dir + "/replay_bag_topics.log", 60000), 0)
        << ReadFile(dir + "/replay_bag_topics.log") << by_topic.Log();
    std::string log = ReadFile(dir + "/replay_bag_topics.log");
    EXPECT_NE(log.find("| synth4d_0/points | 12 | 12 |"), std::string::npos) << log;
    // Rename the rows as the direct replay's to compare them.
    for (const auto& [from, to] :
         {std::pair<std::string, std::string>{"| synth4d_0/points ", "| same-0 "},
          {"| synth4d_1/points ", "| same-1 "}}) {
      log.replace(log.find(from), from.size(), to);
    }
    EXPECT_EQ(accuracy_rows(log), direct_rows) << log;
    EXPECT_EQ(by_topic.Stop(SIGTERM, 15000), 0) << by_topic.Log();
  }

  EXPECT_EQ(cli({"monitor", "--count", "2"}, "monitor.log"), 0) << ReadFile(dir + "/monitor.log");
  const std::string monitor = ReadFile(dir + "/monitor.log");
  EXPECT_NE(monitor.find("robot-0"), std::string::npos) << monitor;
  EXPECT_NE(monitor.find("lidar-1"), std::string::npos) << monitor;

  EXPECT_EQ(cli({"batch", "--synth4d-episode", "0", "--frames", "12", "--points", "256"},
                "batch_inline.log"),
            0)
      << ReadFile(dir + "/batch_inline.log");
  const std::string batch = ReadFile(dir + "/batch_inline.log");
  EXPECT_NE(batch.find("12 frames"), std::string::npos) << batch;
  EXPECT_NE(batch.find("labels:"), std::string::npos) << batch;

  EXPECT_EQ(cli({"batch", "--stream", "robot-1", "--first-seq", "2", "--last-seq", "9"},
                "batch_range.log"),
            0)
      << ReadFile(dir + "/batch_range.log");
  EXPECT_NE(ReadFile(dir + "/batch_range.log").find("8 frames"), std::string::npos);
  // A range the service does not hold: non-zero, one clear line.
  EXPECT_EQ(cli({"batch", "--stream", "robot-1", "--first-seq", "100", "--last-seq", "120"},
                "batch_missing.log"),
            1);
  EXPECT_EQ(serve.Stop(SIGINT, 15000), 0) << serve.Log();
  std::filesystem::remove_all(bag);
}

TEST(ClientsE2E, MisuseExitsNonZeroWithOneLine) {
  const std::string log = ::testing::TempDir() + "/misuse.log";
  EXPECT_NE(RunToExit({PN4D_CLI_BIN, "replay", "--robots", "0"}, log, 10000), 0);
  EXPECT_NE(RunToExit({PN4D_CLI_BIN, "batch"}, log, 10000), 0);
  const std::string out = ReadFile(log);
  EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 1) << out;
}

}  // namespace
}  // namespace pn4d::clients
