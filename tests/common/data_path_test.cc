// The data search path: flag roots before $PN4D_DATA_PATH before the
// install prefix, the source tree and the current directory, and a file
// found in the first root that has it.
#include "common/data_path.h"

#include <gtest/gtest.h>
#include <stdlib.h>

#include <filesystem>
#include <fstream>

namespace pn4d {
namespace {

namespace fs = std::filesystem;

class DataPathTest : public ::testing::Test {
 protected:
  void SetUp() override {
    base_ = fs::temp_directory_path() / ("pn4d_data_path_" + std::to_string(::getpid()));
    fs::remove_all(base_);
    for (const char* root : {"flag", "env1", "env2"}) {
      fs::create_directories(base_ / root / "config/models");
    }
    unsetenv("PN4D_DATA_PATH");
  }
  void TearDown() override {
    SetDataDirs({});
    unsetenv("PN4D_DATA_PATH");
    fs::remove_all(base_);
  }
  std::string Root(const char* name) const { return (base_ / name).string(); }
  // $PN4D_DATA_PATH from parts joined by ':'.
  static void SetEnvPath(const std::vector<std::string>& parts) {
    std::string joined;
    for (size_t i = 0; i < parts.size(); ++i) {
      if (i) joined.push_back(':');
      joined.append(parts[i]);
    }
    setenv("PN4D_DATA_PATH", joined.c_str(), 1);
  }
  void Write(const char* root, const std::string& relative) const {
    std::ofstream(base_ / root / relative) << root;
  }
  fs::path base_;
};

TEST_F(DataPathTest, FlagThenEnvironmentThenInstallThenSourceThenCwd) {
  SetDataDirs({Root("flag")});
  SetEnvPath({Root("env1"), Root("env2")});
  const std::vector<std::string> path = DataSearchPath();
  ASSERT_GE(path.size(), 5u);
  EXPECT_EQ(path[0], Root("flag"));
  EXPECT_EQ(path[1], Root("env1"));
  EXPECT_EQ(path[2], Root("env2"));
  EXPECT_EQ(path[3], PN4D_TEST_INSTALL_DATADIR);
  EXPECT_EQ(path.back(), ".");
  // The test binary lives in <build>/tests inside the checkout: the source
  // tree (the one holding config/models/small.textproto) is on the path.
  bool has_source_tree = false;
  for (const auto& root : path) {
    has_source_tree =
        has_source_tree || fs::exists(fs::path(root) / "config/models/small.textproto");
  }
  EXPECT_TRUE(has_source_tree) << DescribeDataSearchPath();
}

TEST_F(DataPathTest, FirstRootHoldingTheFileWins) {
  SetEnvPath({Root("env1"), Root("env2")});
  Write("env2", "config/models/x.textproto");
  EXPECT_EQ(FindDataFile("config/models/x.textproto"), Root("env2") + "/config/models/x.textproto");
  Write("env1", "config/models/x.textproto");
  EXPECT_EQ(FindDataFile("config/models/x.textproto"), Root("env1") + "/config/models/x.textproto");
  SetDataDirs({Root("flag")});
  Write("flag", "config/models/x.textproto");
  EXPECT_EQ(FindDataFile("config/models/x.textproto"), Root("flag") + "/config/models/x.textproto");
}

TEST_F(DataPathTest, MissingFileIsEmptyAndFoldersAreNotFiles) {
  EXPECT_EQ(FindDataFile("config/models/no_such_preset.textproto"), "");
  SetDataDirs({Root("flag")});
  EXPECT_EQ(FindDataFile("config/models"), "");
}

TEST_F(DataPathTest, EmptyEntriesInTheEnvironmentAreSkipped) {
  SetEnvPath({"", Root("env1"), "", ""});
  const std::vector<std::string> path = DataSearchPath();
  EXPECT_EQ(path[0], Root("env1"));
  for (const auto& root : path) EXPECT_FALSE(root.empty());
}

TEST_F(DataPathTest, RelativeConfigPathsResolveOnTheSearchPath) {
  Write("env2", "config/models/y.textproto");
  // Not found anywhere: unchanged, so the caller's error names it.
  EXPECT_EQ(ResolveDataFile("config/models/y.textproto"), "config/models/y.textproto");
  setenv("PN4D_DATA_PATH", Root("env2").c_str(), 1);
  EXPECT_EQ(ResolveDataFile("config/models/y.textproto"),
            Root("env2") + "/config/models/y.textproto");
  // Absolute paths and paths that exist from the current directory stay.
  EXPECT_EQ(ResolveDataFile("/no/such/file.pn4d"), "/no/such/file.pn4d");
  EXPECT_EQ(ResolveDataFile(""), "");
}

}  // namespace
}  // namespace pn4d
