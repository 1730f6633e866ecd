#include "clients/monitor_table.h"

#include <gtest/gtest.h>

namespace pn4d::clients {
namespace {

TEST(MonitorTable, OneRowPerStreamWithItsLatestLabel) {
  msg::Telemetry t;
  t.service_id("svc");
  t.sessions_active(2);
  t.total().frames_in(30);
  t.total().frames_processed(27);
  t.total().dropped_queue_full(3);
  t.total().end_to_end().p50_us(1500);
  for (const char* id : {"robot-0", "robot-1"}) {
    msg::StreamTelemetry s;
    s.stream_id(id);
    s.frames_in(15);
    s.frames_processed(14);
    s.dropped_queue_full(1);
    s.end_to_end().p50_us(2500);
    s.end_to_end().p99_us(9000);
    t.streams().push_back(s);
  }
  std::map<std::string, LastLabel> last;
  last["robot-0"] = LastLabel{"grasp", 3, 0.75f, msg::STATUS_OK};
  last["robot-1"] = LastLabel{"", -1, 0, msg::STATUS_END_OF_SESSION_IDLE};
  const std::string table = FormatMonitorTable(t, last);
  EXPECT_NE(table.find("sessions 2"), std::string::npos) << table;
  EXPECT_NE(table.find("dropped 3"), std::string::npos) << table;
  EXPECT_NE(table.find("p50 1.50 ms"), std::string::npos) << table;
  const size_t r0 = table.find("robot-0");
  ASSERT_NE(r0, std::string::npos);
  const std::string row0 = table.substr(r0, table.find('\n', r0) - r0);
  EXPECT_NE(row0.find("grasp"), std::string::npos) << row0;
  EXPECT_NE(row0.find("0.75"), std::string::npos) << row0;
  EXPECT_NE(row0.find("2.50"), std::string::npos) << row0;
  EXPECT_NE(row0.find("9.00"), std::string::npos) << row0;
  const size_t r1 = table.find("robot-1");
  const std::string row1 = table.substr(r1, table.find('\n', r1) - r1);
  EXPECT_NE(row1.find("ended(idle)"), std::string::npos) << row1;
  EXPECT_EQ(std::count(table.begin(), table.end(), '\n'), 4);  // summary, header, 2 rows
}

TEST(MonitorTable, AFleetReplicaShowsItsSetAndTheStreamsThatMoved) {
  msg::Telemetry t;
  t.service_id("r1");
  EXPECT_EQ(FormatMonitorTable(t, {}).find("fleet:"), std::string::npos) << "a single service";
  t.fleet_members({"r0", "r1", "r2"});
  t.streams_handed_over(4);
  t.streams_adopted(2);
  t.frames_not_served(17);
  const std::string table = FormatMonitorTable(t, {});
  EXPECT_NE(table.find("fleet: r0, r1, r2  streams handed over 4  adopted 2  frames of other "
                       "replicas 17"),
            std::string::npos)
      << table;
}

msg::FrameLabels FleetLabel(const std::string& stream, const std::string& by,
                            msg::LabelStatus status = msg::STATUS_OK,
                            const std::string& detail = "") {
  msg::FrameLabels l;
  l.stream_id(stream);
  l.served_by(by);
  l.status(status);
  l.status_detail(detail);
  return l;
}

TEST(StreamMoves, AChangeOfReplicaIsAMoveWithItsGapAndHow) {
  constexpr int64_t kMs = 1'000'000;
  StreamMoves moves(2);
  moves.Observe(FleetLabel("robot-0", "r0"), 0);
  moves.Observe(FleetLabel("robot-1", "r1"), 0);
  moves.Observe(FleetLabel("robot-0", "r0"), 50 * kMs);
  // A hand-over's notice is not a move; the next owner's first label is.
  moves.Observe(FleetLabel("robot-0", "r0", msg::STATUS_END_OF_SESSION_MOVED), 60 * kMs);
  moves.Observe(FleetLabel("robot-0", "r2"), 110 * kMs);
  moves.Observe(FleetLabel("robot-1", "r2", msg::STATUS_SESSION_RESET_FAILOVER), 1000 * kMs);
  moves.Observe(FleetLabel("robot-0", "r1", msg::STATUS_OK, "restored from the snapshot"),
                2000 * kMs);
  EXPECT_EQ(moves.total(), 3u);
  ASSERT_EQ(moves.recent().size(), 2u);  // keeps the last 2
  EXPECT_EQ(moves.recent()[0].stream_id, "robot-1");
  EXPECT_DOUBLE_EQ(moves.recent()[0].gap_ms, 1000);
  EXPECT_EQ(moves.recent()[0].how, "history lost");
  EXPECT_EQ(moves.recent()[1].from, "r2");
  EXPECT_EQ(moves.recent()[1].to, "r1");
  EXPECT_EQ(moves.recent()[1].how, "from a snapshot");

  msg::Telemetry t;
  t.service_id("r1");
  t.fleet_members({"r1", "r2"});
  t.sessions_active(4);
  const std::string fleet = FormatFleet({{"r1", t}}, moves);
  EXPECT_NE(fleet.find("replica r1"), std::string::npos) << fleet;
  EXPECT_NE(fleet.find("streams    4"), std::string::npos) << fleet;
  EXPECT_NE(fleet.find("robot-0                  r2 -> r1 after 1890 ms (from a snapshot)"),
            std::string::npos)
      << fleet;
  EXPECT_TRUE(FormatFleet({}, moves).empty());
}

}  // namespace
}  // namespace pn4d::clients
