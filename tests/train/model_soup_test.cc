// Model soups against element-wise brute force: every tensor the weighted
// mean of the files' own, those under a take-from-last prefix the last
// file's, the result a loadable model; and every mismatch refused by name.
#include "train/model_soup.h"

#include <gtest/gtest.h>

#include <cstring>

#include "engine/model.h"
#include "engine/random_model.h"
#include "tests/engine/test_util.h"

namespace pn4d::train {
namespace {

float At(const proto::Tensor& t, size_t i) {
  float v;
  std::memcpy(&v, t.data().data() + 4 * i, 4);
  return v;
}

proto::ModelFile File(uint64_t seed) {
  return RandomModelFile(pn4d::testing::SmallConfig("MTMT", 4), seed);
}

TEST(ModelSoup, EveryTensorIsTheWeightedMeanButThoseTakenFromTheLast) {
  const proto::ModelFile a = File(1), b = File(2), c = File(3);
  proto::ModelFile out;
  ASSERT_TRUE(AverageModelFiles({a, b, c}, {0.2, 0.3, 0.5}, {"heads."}, &out).ok());
  ASSERT_EQ(out.tensors_size(), c.tensors_size());
  int averaged = 0, taken = 0;
  for (int k = 0; k < out.tensors_size(); ++k) {
    const proto::Tensor& t = out.tensors(k);
    ASSERT_EQ(t.name(), c.tensors(k).name());
    ASSERT_EQ(t.data().size(), c.tensors(k).data().size());
    const bool take = t.name().rfind("heads.", 0) == 0;
    (take ? taken : averaged) += 1;
    for (size_t i = 0; i < t.data().size() / 4; ++i) {
      const double want =
          take ? At(c.tensors(k), i)
               : 0.2 * At(a.tensors(k), i) + 0.3 * At(b.tensors(k), i) + 0.5 * At(c.tensors(k), i);
      ASSERT_NEAR(At(t, i), want, 1e-6 * (1 + std::abs(want))) << t.name() << " " << i;
    }
  }
  EXPECT_GT(averaged, 10);
  EXPECT_GT(taken, 0);
  std::unique_ptr<Model> model;
  EXPECT_TRUE(Model::FromModelFile(out, &model).ok());
}

TEST(ModelSoup, RefusesWhatIsNotOneNetworkOrNotAMean) {
  const proto::ModelFile a = File(1), b = File(2);
  proto::ModelFile out;
  auto message = [&](const std::vector<proto::ModelFile>& files, const std::vector<double>& w,
                     const std::vector<std::string>& take = {}) {
    const Status s = AverageModelFiles(files, w, take, &out);
    EXPECT_EQ(s.code(), Status::Code::kInvalidArgument);
    return s.message();
  };
  EXPECT_NE(message({a}, {1.0}).find("expected at least 2"), std::string::npos);
  EXPECT_NE(message({a, b}, {1.0}).find("expected one per file"), std::string::npos);
  EXPECT_NE(message({a, b}, {0.5, 0.6}).find("sum to 1.1"), std::string::npos);
  EXPECT_NE(message({a, b}, {0.0, 1.0}).find("expected > 0"), std::string::npos);
  // Another network.
  const proto::ModelFile other = RandomModelFile(pn4d::testing::SmallConfig("MMTT", 4), 2);
  EXPECT_NE(message({other, b}, {0.5, 0.5}).find("another network"), std::string::npos);
  // A tensor of another shape: named, and the way out named too.
  proto::ModelFile reshaped = a;
  proto::Tensor* t = reshaped.mutable_tensors(reshaped.tensors_size() - 1);
  t->add_shape(1);
  const std::string name = t->name();
  const std::string m = message({reshaped, b}, {0.5, 0.5});
  EXPECT_NE(m.find("'" + name + "'"), std::string::npos) << m;
  EXPECT_NE(m.find("--take-from-last"), std::string::npos) << m;
  EXPECT_TRUE(AverageModelFiles({reshaped, b}, {0.5, 0.5}, {name}, &out).ok());
}

}  // namespace
}  // namespace pn4d::train
