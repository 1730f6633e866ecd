// HDF5 in the HOI4D layout: round trips through the writer and the streaming
// reader, multi-file splits, bare HOI4D files (three datasets only), and every
// rejected input naming the file, the dataset and the index.
#include "datasets/hoi4d_h5.h"

#include <gtest/gtest.h>
#include <hdf5.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <thread>

#include "datasets/hdf5_handle.h"
#include "datasets/synth4d.h"

namespace pn4d::datasets {
namespace {

namespace fs = std::filesystem;

class Hoi4dH5Test : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("pn4d_h5_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
    Synth4DConfig c;
    c.frames = 12;
    c.points = 64;
    ASSERT_TRUE(Synth4D::Create(c, &gen_).ok());
  }
  void TearDown() override { fs::remove_all(dir_); }

  std::string Path(const std::string& name) const { return (dir_ / name).string(); }

  Hoi4dWriter::Options Options() const {
    Hoi4dWriter::Options o;
    o.frames = 12;
    o.points = 64;
    o.classes = gen_->classes();
    return o;
  }

  // Writes episodes [first, first + count) of the generator.
  void Write(const std::string& path, int64_t first, int count) {
    std::unique_ptr<Hoi4dWriter> w;
    ASSERT_TRUE(Hoi4dWriter::Create(path, Options(), &w).ok());
    for (int i = 0; i < count; ++i) {
      Episode e;
      ASSERT_TRUE(gen_->Generate(first + i, &e).ok());
      const Status s = w->Append(e);
      ASSERT_TRUE(s.ok()) << s.ToString();
    }
    ASSERT_TRUE(w->Close().ok());
  }

  fs::path dir_;
  std::unique_ptr<Synth4D> gen_;
};

void ExpectSameEpisode(const Episode& a, const Episode& b) {
  ASSERT_EQ(a.num_frames(), b.num_frames());
  for (int f = 0; f < a.num_frames(); ++f) EXPECT_EQ(a.frames[f], b.frames[f]) << "frame " << f;
  EXPECT_TRUE(a.centers.isApprox(b.centers));
  EXPECT_EQ(a.action_labels, b.action_labels);
  EXPECT_EQ(a.point_labels, b.point_labels);
  EXPECT_EQ(a.clip_label, b.clip_label);
}

TEST_F(Hoi4dH5Test, RoundTripReadsAnyEpisodeOnDemand) {
  Write(Path("a.h5"), 0, 5);
  std::unique_ptr<Hoi4dReader> r;
  ASSERT_TRUE(Hoi4dReader::Open(Path("a.h5"), &r).ok());
  EXPECT_EQ(r->num_episodes(), 5);
  EXPECT_EQ(r->num_frames(), 12);
  EXPECT_EQ(r->num_points(), 64);
  EXPECT_TRUE(r->has_point_labels());
  EXPECT_TRUE(r->has_clip_labels());
  EXPECT_EQ(r->classes().action, Synth4DActionNames());
  EXPECT_EQ(r->classes().point, Synth4DPointNames());
  EXPECT_EQ(r->num_action_classes(), kNumActions);
  // Out of order: the last first.
  for (int64_t i : {4, 0, 2}) {
    Episode got, want;
    ASSERT_TRUE(r->Read(i, &got).ok());
    ASSERT_TRUE(gen_->Generate(i, &want).ok());
    ExpectSameEpisode(got, want);
  }
  Episode e;
  const Status s = r->Read(5, &e);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("episode 5 out of range"), std::string::npos);
}

TEST_F(Hoi4dH5Test, SeveralFilesAreOneSplit) {
  Write(Path("train1.h5"), 0, 3);
  Write(Path("train2.h5"), 3, 2);
  std::unique_ptr<Hoi4dReader> r;
  ASSERT_TRUE(Hoi4dReader::Open({Path("train1.h5"), Path("train2.h5")}, &r).ok());
  EXPECT_EQ(r->num_episodes(), 5);
  for (int64_t i = 0; i < 5; ++i) {
    Episode got, want;
    ASSERT_TRUE(r->Read(i, &got).ok());
    ASSERT_TRUE(gen_->Generate(i, &want).ok());
    ExpectSameEpisode(got, want);
  }
}

TEST_F(Hoi4dH5Test, ConcurrentReadsFromOneReader) {
  Write(Path("a.h5"), 0, 4);
  std::unique_ptr<Hoi4dReader> r;
  ASSERT_TRUE(Hoi4dReader::Open(Path("a.h5"), &r).ok());
  std::vector<Episode> want(4);
  for (int i = 0; i < 4; ++i) ASSERT_TRUE(gen_->Generate(i, &want[i]).ok());
  std::atomic<int> mismatches{0};
  auto reader = [&](int offset) {
    for (int k = 0; k < 40; ++k) {
      const int i = (k + offset) % 4;
      Episode e;
      if (!r->Read(i, &e).ok() || e.frames[5] != want[i].frames[5] ||
          e.point_labels != want[i].point_labels) {
        ++mismatches;
      }
    }
  };
  std::thread a(reader, 0), b(reader, 1), c(reader, 2);
  a.join();
  b.join();
  c.join();
  EXPECT_EQ(mismatches.load(), 0);
}

TEST_F(Hoi4dH5Test, LidarFieldsRoundTrip) {
  Synth4DConfig c;
  c.sensor = SensorMode::kLidar;
  c.frames = 9;
  c.points = 2048;
  c.lidar_rings = 32;
  c.lidar_azimuth_steps = 256;
  std::unique_ptr<Synth4D> g;
  ASSERT_TRUE(Synth4D::Create(c, &g).ok());
  Hoi4dWriter::Options o;
  o.frames = 9;
  o.points = 2048;
  o.classes = g->classes();
  o.lidar_fields = true;
  o.deflate_level = 4;
  Episode want, got;
  ASSERT_TRUE(g->Generate(0, &want).ok());
  {
    std::unique_ptr<Hoi4dWriter> w;
    ASSERT_TRUE(Hoi4dWriter::Create(Path("lidar.h5"), o, &w).ok());
    const Status s = w->Append(want);
    ASSERT_TRUE(s.ok()) << s.ToString();
  }  // the destructor closes
  std::unique_ptr<Hoi4dReader> r;
  ASSERT_TRUE(Hoi4dReader::Open(Path("lidar.h5"), &r).ok());
  ASSERT_TRUE(r->has_lidar_fields());
  ASSERT_TRUE(r->Read(0, &got).ok());
  ExpectSameEpisode(got, want);
  for (int f = 0; f < 9; ++f) {
    EXPECT_EQ(got.lidar[f].intensity, want.lidar[f].intensity);
    EXPECT_EQ(got.lidar[f].ring, want.lidar[f].ring);
    EXPECT_EQ(got.lidar[f].time, want.lidar[f].time);
  }
}

// A file as HOI4D ships it: pcd, center and label only, no attributes, labels
// stored as int64 and points as float32, written here with the HDF5 C API.
void WriteBareHoi4d(const std::string& path, hsize_t n, hsize_t t, hsize_t np, int64_t bad_label,
                    int pcd_rank = 4) {
  const hid_t f = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  std::vector<float> pcd(n * t * np * 3);
  for (size_t i = 0; i < pcd.size(); ++i) pcd[i] = static_cast<float>(i % 97) * 0.01f;
  std::vector<float> center(n * t * 3, 0.5f);
  std::vector<int64_t> label(n * t);
  for (size_t i = 0; i < label.size(); ++i) label[i] = static_cast<int64_t>(i % 4);
  if (bad_label != 0) label[t + 2] = bad_label;  // episode 1, frame 2
  auto put = [&](const char* name, int rank, const hsize_t* dims, hid_t type, const void* data) {
    const hid_t space = H5Screate_simple(rank, dims, nullptr);
    const hid_t ds = H5Dcreate2(f, name, type, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    H5Dwrite(ds, type == H5T_STD_I64LE ? H5T_NATIVE_INT64 : H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL,
             H5P_DEFAULT, data);
    H5Dclose(ds);
    H5Sclose(space);
  };
  const hsize_t pd[4] = {n, t, np, 3}, pd3[3] = {n, t * np, 3}, cd[3] = {n, t, 3}, ld[2] = {n, t};
  if (pcd_rank == 4) {
    put("pcd", 4, pd, H5T_IEEE_F32LE, pcd.data());
  } else {
    put("pcd", 3, pd3, H5T_IEEE_F32LE, pcd.data());
  }
  put("center", 3, cd, H5T_IEEE_F32LE, center.data());
  put("label", 2, ld, H5T_STD_I64LE, label.data());
  H5Fclose(f);
}

TEST_F(Hoi4dH5Test, ReadsBareHoi4dFiles) {
  WriteBareHoi4d(Path("hoi4d.h5"), 3, 5, 8, 0);
  std::unique_ptr<Hoi4dReader> r;
  const Status s = Hoi4dReader::Open(Path("hoi4d.h5"), &r);
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_FALSE(r->has_point_labels());
  EXPECT_FALSE(r->has_clip_labels());
  EXPECT_TRUE(r->classes().action.empty());
  EXPECT_EQ(r->num_action_classes(), 4);  // labels 0..3 seen
  Episode e;
  ASSERT_TRUE(r->Read(2, &e).ok());
  EXPECT_EQ(e.num_frames(), 5);
  EXPECT_EQ(e.frames[0].rows(), 8);
  EXPECT_FALSE(e.has_point_labels());
  EXPECT_EQ(e.clip_label, -1);
  // Element (episode 2, frame 1, point 3, y) of the row-major array.
  const size_t flat = ((2 * 5 + 1) * 8 + 3) * 3 + 1;
  EXPECT_FLOAT_EQ(e.frames[1](3, 1), static_cast<float>(flat % 97) * 0.01f);
  EXPECT_EQ(e.action_labels[4], static_cast<int>((2 * 5 + 4) % 4));
}

void ExpectError(const Status& s, std::initializer_list<const char*> parts) {
  ASSERT_FALSE(s.ok());
  for (const char* p : parts) {
    EXPECT_NE(s.message().find(p), std::string::npos) << "'" << p << "' not in: " << s.message();
  }
}

TEST_F(Hoi4dH5Test, MissingDataset) {
  const std::string path = Path("nolabel.h5");
  WriteBareHoi4d(path, 2, 4, 8, 0);
  const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  H5Ldelete(f, "label", H5P_DEFAULT);
  H5Fclose(f);
  std::unique_ptr<Hoi4dReader> r;
  ExpectError(Hoi4dReader::Open(path, &r), {path.c_str(), "'label'", "missing"});
}

TEST_F(Hoi4dH5Test, WrongRankOrShape) {
  const std::string path = Path("rank.h5");
  WriteBareHoi4d(path, 2, 4, 8, 0, /*pcd_rank=*/3);
  std::unique_ptr<Hoi4dReader> r;
  ExpectError(Hoi4dReader::Open(path, &r), {path.c_str(), "'pcd'", "rank 3"});

  // Center with the wrong T.
  const std::string p2 = Path("shape.h5");
  WriteBareHoi4d(p2, 2, 4, 8, 0);
  const hid_t f = H5Fopen(p2.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  H5Ldelete(f, "center", H5P_DEFAULT);
  const hsize_t cd[3] = {2, 5, 3};
  const hid_t space = H5Screate_simple(3, cd, nullptr);
  H5Dclose(H5Dcreate2(f, "center", H5T_IEEE_F32LE, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT));
  H5Sclose(space);
  H5Fclose(f);
  ExpectError(Hoi4dReader::Open(p2, &r), {p2.c_str(), "'center'", "(2, 5, 3)", "(2, 4, 3)"});
}

TEST_F(Hoi4dH5Test, LabelOutOfRange) {
  const std::string path = Path("neg.h5");
  WriteBareHoi4d(path, 3, 4, 8, -3);
  std::unique_ptr<Hoi4dReader> r;
  ExpectError(Hoi4dReader::Open(path, &r), {path.c_str(), "'label'", "episode 1 frame 2", "-3"});

  // Against named classes: a label past the end of the names.
  const std::string named = Path("named.h5");
  Write(named, 0, 2);
  const hid_t f = H5Fopen(named.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  const hid_t ds = H5Dopen2(f, "label", H5P_DEFAULT);
  std::vector<int64_t> labels(24);
  H5Dread(ds, H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, labels.data());
  labels[12 + 7] = kNumActions;  // episode 1, frame 7
  H5Dwrite(ds, H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, labels.data());
  H5Dclose(ds);
  H5Fclose(f);
  ExpectError(Hoi4dReader::Open(named, &r), {named.c_str(), "'label'", "episode 1 frame 7", "12"});

  // The writer refuses an episode whose labels are out of range.
  std::unique_ptr<Hoi4dWriter> w;
  ASSERT_TRUE(Hoi4dWriter::Create(Path("w.h5"), Options(), &w).ok());
  Episode e;
  ASSERT_TRUE(gen_->Generate(0, &e).ok());
  e.point_labels[3][5] = 99;
  ExpectError(w->Append(e), {"point label of frame 3", "99"});
  e.point_labels[3][5] = 0;
  e.frames[2].conservativeResize(10, 3);
  ExpectError(w->Append(e), {"frame 2 has 10 points, expected 64"});
}

TEST_F(Hoi4dH5Test, PointLabelOutOfRangeIsReportedOnRead) {
  const std::string path = Path("pl.h5");
  Write(path, 0, 2);
  const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  const hid_t ds = H5Dopen2(f, "point_label", H5P_DEFAULT);
  std::vector<int16_t> pl(2 * 12 * 64);
  H5Dread(ds, H5T_NATIVE_INT16, H5S_ALL, H5S_ALL, H5P_DEFAULT, pl.data());
  pl[(1 * 12 + 4) * 64 + 9] = 40;  // episode 1, frame 4, point 9
  H5Dwrite(ds, H5T_NATIVE_INT16, H5S_ALL, H5S_ALL, H5P_DEFAULT, pl.data());
  H5Dclose(ds);
  H5Fclose(f);
  std::unique_ptr<Hoi4dReader> r;
  ASSERT_TRUE(Hoi4dReader::Open(path, &r).ok());
  Episode e;
  EXPECT_TRUE(r->Read(0, &e).ok());
  ExpectError(r->Read(1, &e), {path.c_str(), "'point_label'", "episode 1 frame 4 point 9", "40"});
}

TEST_F(Hoi4dH5Test, TruncatedAndCorruptFiles) {
  const std::string path = Path("cut.h5");
  Write(path, 0, 6);
  const auto size = fs::file_size(path);

  // Cut in half: HDF5 cannot open it (its superblock's end-of-file is past
  // the real end).
  const std::string cut = Path("half.h5");
  fs::copy_file(path, cut);
  fs::resize_file(cut, size / 2);
  std::unique_ptr<Hoi4dReader> r;
  ExpectError(Hoi4dReader::Open(cut, &r), {cut.c_str()});

  // Garbage over the raw data of the middle: the Fletcher-32 checksum of the
  // chunk fails when (and only when) that episode is read.
  const std::string bad = Path("bad.h5");
  fs::copy_file(path, bad);
  {
    std::fstream io(bad, std::ios::in | std::ios::out | std::ios::binary);
    std::vector<char> bytes(size);
    io.read(bytes.data(), static_cast<std::streamsize>(size));
    // Find the bytes of episode 3's first point (a float32 triple) and smash them.
    Episode e3;
    ASSERT_TRUE(gen_->Generate(3, &e3).ok());
    const char* needle = reinterpret_cast<const char*>(e3.frames[0].data());
    auto at = std::search(bytes.begin(), bytes.end(), needle, needle + 12);
    ASSERT_NE(at, bytes.end());
    io.seekp(at - bytes.begin());
    const char junk[16] = {'j', 'u', 'n', 'k', 'j', 'u', 'n', 'k', 'j', 'u', 'n', 'k'};
    io.write(junk, 16);
  }
  ASSERT_TRUE(Hoi4dReader::Open(bad, &r).ok());
  Episode e;
  EXPECT_TRUE(r->Read(2, &e).ok());
  ExpectError(r->Read(3, &e), {bad.c_str(), "'pcd'", "episode 3"});

  // Not HDF5 at all.
  const std::string text = Path("text.h5");
  std::ofstream(text) << "hello";
  ExpectError(Hoi4dReader::Open(text, &r), {text.c_str(), "not a readable HDF5 file"});
  ExpectError(Hoi4dReader::Open(Path("absent.h5"), &r), {"absent.h5", "no such file"});
}

// A class-name list longer than any dataset has is refused before libhdf5
// reads it: the count comes from the file.
TEST_F(Hoi4dH5Test, AClassListOverTheBoundIsRefusedUnread) {
  const std::string path = Path("many_classes.h5");
  Write(path, 0, 1);
  const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  std::vector<std::string> names;
  for (uint64_t i = 0; i <= kMaxStringListEntries; ++i)
    names.push_back("class" + std::to_string(i));
  const hid_t root = H5Gopen2(f, "/", H5P_DEFAULT);
  if (H5Aexists(root, "action_classes") > 0) H5Adelete(root, "action_classes");
  ASSERT_TRUE(WriteStringListAttribute(root, "action_classes", names).ok());
  H5Gclose(root);
  H5Fclose(f);
  std::unique_ptr<Hoi4dReader> r;
  ExpectError(Hoi4dReader::Open(path, &r),
              {path.c_str(), "action_classes", "1025 strings", "at most 1024"});
}

TEST_F(Hoi4dH5Test, SplitFilesMustAgree) {
  Write(Path("a.h5"), 0, 1);
  WriteBareHoi4d(Path("b.h5"), 1, 12, 64, 0);
  std::unique_ptr<Hoi4dReader> r;
  ExpectError(Hoi4dReader::Open({Path("a.h5"), Path("b.h5")}, &r), {"b.h5", "action_classes"});
  WriteBareHoi4d(Path("c.h5"), 1, 12, 32, 0);
  ExpectError(Hoi4dReader::Open({Path("b.h5"), Path("c.h5")}, &r), {"c.h5", "N=32"});
}

}  // namespace
}  // namespace pn4d::datasets
