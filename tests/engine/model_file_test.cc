// Every bad model file a user can produce is rejected with a message that
// names the problem.
#include "engine/model_file.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "tests/engine/test_util.h"

namespace pn4d {
namespace {

class ModelFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    config_ = testing::SmallConfig("MT");
    file_ = RandomModelFile(config_, 3);
    path_ = (std::filesystem::temp_directory_path() /
             ("pn4d_model_file_test_" + std::to_string(::getpid()) + ".pn4d"))
                .string();
  }
  void TearDown() override { std::filesystem::remove(path_); }

  // Writes `file`, loads it, and returns the load status.
  Status WriteAndLoad(const proto::ModelFile& file) {
    EXPECT_TRUE(WriteModelFile(path_, file).ok());
    std::unique_ptr<Model> m;
    return Model::Load(path_, &m);
  }
  proto::Tensor* Find(proto::ModelFile* f, const std::string& name) {
    for (auto& t : *f->mutable_tensors()) {
      if (t.name() == name) return &t;
    }
    ADD_FAILURE() << "no tensor " << name;
    return nullptr;
  }
  static void ExpectMessage(const Status& s, const std::string& part) {
    EXPECT_FALSE(s.ok());
    EXPECT_NE(s.message().find(part), std::string::npos) << s.ToString();
  }

  ModelConfig config_;
  proto::ModelFile file_;
  std::string path_;
};

TEST_F(ModelFileTest, ValidFileLoads) {
  Status s = WriteAndLoad(file_);
  EXPECT_TRUE(s.ok()) << s.ToString();
}

TEST_F(ModelFileTest, RejectsTruncatedFile) {
  ASSERT_TRUE(WriteModelFile(path_, file_).ok());
  const auto size = std::filesystem::file_size(path_);
  for (double frac : {0.5, 0.9, 0.999}) {
    ASSERT_TRUE(WriteModelFile(path_, file_).ok());
    std::filesystem::resize_file(path_, static_cast<uintmax_t>(size * frac));
    std::unique_ptr<Model> m;
    Status s = Model::Load(path_, &m);
    EXPECT_FALSE(s.ok()) << "cut at " << frac;
    EXPECT_TRUE(s.message().find("truncated") != std::string::npos) << s.ToString();
  }
}

TEST_F(ModelFileTest, RejectsUnknownVersion) {
  file_.set_version(kModelFileVersion + 1);
  std::ofstream(path_, std::ios::binary) << file_.SerializeAsString();
  std::unique_ptr<Model> m;
  Status s = Model::Load(path_, &m);
  ExpectMessage(s, "version 2, this build reads version 1");
}

TEST_F(ModelFileTest, RejectsMissingTensor) {
  auto* tensors = file_.mutable_tensors();
  for (int i = 0; i < tensors->size(); ++i) {
    if (tensors->Get(i).name() == "temporal.layers.0.mixer.A_log") {
      tensors->DeleteSubrange(i, 1);
      break;
    }
  }
  ExpectMessage(WriteAndLoad(file_),
                "missing tensor 'temporal.layers.0.mixer.A_log' (expected shape [64, 4])");
}

TEST_F(ModelFileTest, RejectsExtraTensor) {
  float v = 1.f;
  AddTensor(&file_, "temporal.layers.9.mixer.D", {1}, &v);
  ExpectMessage(WriteAndLoad(file_), "unexpected tensor 'temporal.layers.9.mixer.D'");
}

TEST_F(ModelFileTest, RejectsWrongShape) {
  proto::Tensor* t = Find(&file_, "heads.action_seg.weight");
  t->set_shape(0, 6);
  ExpectMessage(WriteAndLoad(file_),
                "tensor 'heads.action_seg.weight' has shape [6, 32], expected [5, 32]");
}

TEST_F(ModelFileTest, RejectsWrongByteCount) {
  proto::Tensor* t = Find(&file_, "temporal.norm.bias");
  t->mutable_data()->resize(t->data().size() - 4);
  ExpectMessage(WriteAndLoad(file_), "tensor 'temporal.norm.bias' holds 124 bytes, expected 128");
}

TEST_F(ModelFileTest, RejectsNanAndInfWeights) {
  for (float bad : {NAN, INFINITY}) {
    proto::ModelFile f = file_;
    proto::Tensor* t = Find(&f, "extractor.sa1.mlp0.weight");
    float* data = reinterpret_cast<float*>(t->mutable_data()->data());
    data[5] = bad;
    ExpectMessage(WriteAndLoad(f), "tensor 'extractor.sa1.mlp0.weight' holds a non-finite value");
  }
}

TEST_F(ModelFileTest, RejectsInvalidConfigNamingTheField) {
  file_.mutable_config()->set_layers("MXT");
  ExpectMessage(WriteAndLoad(file_), "config field 'layers'");
}

TEST_F(ModelFileTest, RejectsGarbage) {
  std::ofstream(path_, std::ios::binary) << "this is not a model file at all";
  std::unique_ptr<Model> m;
  EXPECT_FALSE(Model::Load(path_, &m).ok());
}

TEST_F(ModelFileTest, MissingFileNamesThePath) {
  std::unique_ptr<Model> m;
  ExpectMessage(Model::Load("/nonexistent/model.pn4d", &m), "/nonexistent/model.pn4d");
}

}  // namespace
}  // namespace pn4d
