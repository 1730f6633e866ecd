// Stream recordings: in-order round trips with and without ground truth,
// appending, a torn tail read with a warning (and trimmed on append), and a
// damaged record reported with its index and offset.
#include "datasets/recording.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

namespace pn4d::datasets {
namespace {

namespace fs = std::filesystem;

RecordedFrame MakeFrame(uint64_t seq, int points, bool truth) {
  RecordedFrame f;
  f.stream_id = seq % 2 ? "robot-b" : "robot-a";
  f.seq = seq;
  f.stamp_ns = 1'000'000'000ll + static_cast<int64_t>(seq) * 66'666'667ll;
  f.points.resize(points, 3);
  for (int i = 0; i < points; ++i) {
    f.points.row(i) << 0.01f * static_cast<float>(i), -0.5f + static_cast<float>(seq), 0.25f;
  }
  if (truth) {
    f.action_label = static_cast<int>(seq % 12);
    f.clip_label = 3;
    f.episode_id = 42;
    f.point_labels.assign(static_cast<size_t>(points), 2);
    f.lidar.intensity.assign(static_cast<size_t>(points), 0.5f);
    f.lidar.ring.assign(static_cast<size_t>(points), 7);
    f.lidar.time.assign(static_cast<size_t>(points), 0.01f);
  }
  return f;
}

void ExpectEqual(const RecordedFrame& a, const RecordedFrame& b) {
  EXPECT_EQ(a.stream_id, b.stream_id);
  EXPECT_EQ(a.seq, b.seq);
  EXPECT_EQ(a.stamp_ns, b.stamp_ns);
  EXPECT_EQ(a.points, b.points);
  EXPECT_EQ(a.action_label, b.action_label);
  EXPECT_EQ(a.clip_label, b.clip_label);
  EXPECT_EQ(a.episode_id, b.episode_id);
  EXPECT_EQ(a.point_labels, b.point_labels);
  EXPECT_EQ(a.lidar.intensity, b.lidar.intensity);
  EXPECT_EQ(a.lidar.ring, b.lidar.ring);
  EXPECT_EQ(a.lidar.time, b.lidar.time);
}

class RecordingTest : public ::testing::Test {
 protected:
  void SetUp() override {
    path_ = (fs::temp_directory_path() /
             ("pn4d_rec_" + std::to_string(::getpid()) + "_" +
              ::testing::UnitTest::GetInstance()->current_test_info()->name() + ".pn4drec"))
                .string();
  }
  void TearDown() override { fs::remove(path_); }

  void WriteFrames(bool append, uint64_t first, int count) {
    std::unique_ptr<RecordingWriter> w;
    ASSERT_TRUE(RecordingWriter::Open(path_, append, &w).ok());
    for (int i = 0; i < count; ++i) {
      ASSERT_TRUE(w->Write(MakeFrame(first + i, 5 + i, i % 2 == 0)).ok());
    }
    ASSERT_TRUE(w->Close().ok());
  }

  // Reads every frame; returns the final status of Next.
  Status ReadAll(std::vector<RecordedFrame>* frames, std::string* warning) {
    std::unique_ptr<RecordingReader> r;
    PN4D_RETURN_IF_ERROR(RecordingReader::Open(path_, &r));
    while (true) {
      RecordedFrame f;
      bool end = false;
      PN4D_RETURN_IF_ERROR(r->Next(&f, &end));
      if (end) break;
      frames->push_back(std::move(f));
    }
    *warning = r->warning();
    return Status::Ok();
  }

  std::string path_;
};

TEST_F(RecordingTest, RoundTripInOrder) {
  WriteFrames(false, 0, 6);
  std::vector<RecordedFrame> frames;
  std::string warning;
  ASSERT_TRUE(ReadAll(&frames, &warning).ok());
  EXPECT_TRUE(warning.empty());
  ASSERT_EQ(frames.size(), 6u);
  for (int i = 0; i < 6; ++i) ExpectEqual(frames[i], MakeFrame(i, 5 + i, i % 2 == 0));
  // Frames without ground truth read back as "absent".
  EXPECT_EQ(frames[1].action_label, -1);
  EXPECT_TRUE(frames[1].point_labels.empty());
}

TEST_F(RecordingTest, AppendContinuesTheRecording) {
  WriteFrames(false, 0, 3);
  WriteFrames(true, 3, 2);
  std::vector<RecordedFrame> frames;
  std::string warning;
  ASSERT_TRUE(ReadAll(&frames, &warning).ok());
  ASSERT_EQ(frames.size(), 5u);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(frames[i].seq, static_cast<uint64_t>(i));
}

// Found by fuzz_recording: a record header claiming up to 1 GiB made the
// reader allocate (and zero) that much before finding the file shorter.
// Now the length is held against the bytes left first.
TEST_F(RecordingTest, ARecordLongerThanTheFileIsATornTailNotAnAllocation) {
  WriteFrames(false, 0, 2);
  {
    std::ofstream out(path_, std::ios::binary | std::ios::app);
    const unsigned char head[8] = {0xff, 0xff, 0xff, 0x3f, 0, 0, 0, 0};  // 1 GiB - 1 bytes
    out.write(reinterpret_cast<const char*>(head), 8);
  }
  std::vector<RecordedFrame> frames;
  std::string warning;
  ASSERT_TRUE(ReadAll(&frames, &warning).ok());
  EXPECT_EQ(frames.size(), 2u);
  EXPECT_NE(warning.find("truncated record (0 of 1073741823 bytes)"), std::string::npos) << warning;
}

TEST_F(RecordingTest, TruncatedTailIsToleratedWithAWarning) {
  WriteFrames(false, 0, 4);
  const auto full = fs::file_size(path_);
  fs::resize_file(path_, full - 7);  // into the last record's payload
  std::vector<RecordedFrame> frames;
  std::string warning;
  ASSERT_TRUE(ReadAll(&frames, &warning).ok());
  EXPECT_EQ(frames.size(), 3u);
  EXPECT_NE(warning.find("truncated record"), std::string::npos) << warning;
  EXPECT_NE(warning.find("record 3"), std::string::npos) << warning;

  // A cut inside a record header is a torn tail too.
  WriteFrames(false, 0, 2);
  fs::resize_file(path_, fs::file_size(path_) + 3);  // 3 zero bytes: a partial header
  frames.clear();
  ASSERT_TRUE(ReadAll(&frames, &warning).ok());
  EXPECT_EQ(frames.size(), 2u);
  EXPECT_NE(warning.find("truncated record header"), std::string::npos) << warning;

  // Appending after a torn tail trims it first: the new frames follow the
  // last good one.
  WriteFrames(true, 2, 1);
  frames.clear();
  ASSERT_TRUE(ReadAll(&frames, &warning).ok());
  EXPECT_TRUE(warning.empty()) << warning;
  ASSERT_EQ(frames.size(), 3u);
  EXPECT_EQ(frames[2].seq, 2u);
}

TEST_F(RecordingTest, DamagedRecordIsCorrupt) {
  WriteFrames(false, 0, 3);
  {
    std::fstream io(path_, std::ios::in | std::ios::out | std::ios::binary);
    io.seekp(-10, std::ios::end);  // inside the last payload
    io.put('\x7f');
  }
  std::vector<RecordedFrame> frames;
  std::string warning;
  const Status s = ReadAll(&frames, &warning);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), Status::Code::kCorrupt);
  EXPECT_NE(s.message().find("record 2 at byte"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("checksum"), std::string::npos) << s.message();
  EXPECT_EQ(frames.size(), 2u);
}

TEST_F(RecordingTest, RejectsForeignFilesAndBadFrames) {
  std::ofstream(path_) << "not a recording at all";
  std::unique_ptr<RecordingReader> r;
  Status s = RecordingReader::Open(path_, &r);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("not a pn4d recording"), std::string::npos);
  std::unique_ptr<RecordingWriter> w;
  EXPECT_FALSE(RecordingWriter::Open(path_, true, &w).ok());  // no appending to a stranger
  EXPECT_FALSE(RecordingReader::Open(path_ + ".absent", &r).ok());

  ASSERT_TRUE(RecordingWriter::Open(path_, false, &w).ok());
  RecordedFrame f = MakeFrame(0, 4, true);
  f.point_labels.resize(3);
  s = w->Write(f);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("one entry per point (4)"), std::string::npos) << s.message();
}

}  // namespace
}  // namespace pn4d::datasets
