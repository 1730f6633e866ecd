#include "train/dataset.h"

#include <atomic>
#include <memory>
#include <thread>

#include "datasets/hoi4d_h5.h"
#include "datasets/synth4d.h"

namespace pn4d::train {
namespace {

Status GenerateSynth4D(const proto::Synth4DData& d, int model_points, int threads,
                       const std::function<void(int64_t, int64_t)>& progress, DataSplits* out) {
  datasets::Synth4DConfig sc;
  sc.seed = d.seed();
  if (d.frames() > 0) sc.frames = d.frames();
  sc.points = d.points() > 0 ? d.points() : model_points;
  sc.tasks.assign(d.tasks().begin(), d.tasks().end());
  std::unique_ptr<datasets::Synth4D> gen;
  PN4D_RETURN_IF_ERROR(datasets::Synth4D::Create(sc, &gen).WithContext("data.synth4d"));
  // One generator per training length: a Synth4D plays its scripts in its
  // config's frames.
  std::vector<std::unique_ptr<datasets::Synth4D>> train_gens;
  for (int t : d.train_frames()) {
    datasets::Synth4DConfig tc = sc;
    tc.frames = t;
    train_gens.emplace_back();
    PN4D_RETURN_IF_ERROR(
        datasets::Synth4D::Create(tc, &train_gens.back()).WithContext("data.synth4d.train_frames"));
  }
  const int64_t held_end = d.train_episodes() + d.val_episodes() + d.test_episodes();
  const int64_t total = held_end + d.extra_train_episodes();
  auto generator_of = [&](int64_t i) -> const datasets::Synth4D& {
    const bool training = i < d.train_episodes() || i >= held_end;
    if (!training || train_gens.empty()) return *gen;
    return *train_gens[static_cast<size_t>(i) % train_gens.size()];
  };
  std::vector<datasets::Episode> all(total);
  std::vector<Status> errors(total);
  std::atomic<int64_t> next{0}, done{0};
  auto worker = [&] {
    for (int64_t i = next++; i < total; i = next++) {
      errors[i] = generator_of(i).Generate(i, &all[i]);
      ++done;
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(worker);
  // The calling thread works too and reports progress between its episodes.
  for (int64_t i = next++; i < total; i = next++) {
    errors[i] = generator_of(i).Generate(i, &all[i]);
    ++done;
    if (progress) progress(done.load(), total);
  }
  for (auto& th : pool) th.join();
  if (progress) progress(total, total);
  for (int64_t i = 0; i < total; ++i) {
    if (!errors[i].ok()) return errors[i].WithContext("synth4d episode " + std::to_string(i));
  }
  auto take = [&](int64_t begin, int64_t count, std::vector<datasets::Episode>* v) {
    for (int64_t i = begin; i < begin + count; ++i) v->push_back(std::move(all[i]));
  };
  take(0, d.train_episodes(), &out->train);
  take(d.train_episodes(), d.val_episodes(), &out->val);
  take(d.train_episodes() + d.val_episodes(), d.test_episodes(), &out->test);
  take(held_end, d.extra_train_episodes(), &out->train);
  out->classes = gen->classes();
  out->frame_rate_hz = sc.fps;
  out->action_classes = static_cast<int>(out->classes.action.size());
  out->clip_classes = static_cast<int>(out->classes.clip.size());
  out->point_classes = static_cast<int>(out->classes.point.size());
  out->description =
      "synth4d seed " + std::to_string(sc.seed) + ", T " + std::to_string(sc.frames) + ", N " +
      std::to_string(sc.points) + ", episodes train [0, " + std::to_string(d.train_episodes()) +
      ") val [" + std::to_string(d.train_episodes()) + ", " +
      std::to_string(d.train_episodes() + d.val_episodes()) + ") test [" +
      std::to_string(d.train_episodes() + d.val_episodes()) + ", " + std::to_string(held_end) +
      ")" +
      (d.extra_train_episodes() > 0
           ? " extra train [" + std::to_string(held_end) + ", " + std::to_string(total) + ")"
           : std::string());
  if (!train_gens.empty()) {
    out->description += ", training T in turn";
    for (int t : d.train_frames()) {
      out->description += ' ';
      out->description += std::to_string(t);
    }
  }
  return Status::Ok();
}

Status ReadHoi4d(const google::protobuf::RepeatedPtrField<std::string>& files,
                 const std::string& field, std::vector<datasets::Episode>* out,
                 datasets::Hoi4dReader** keep, std::unique_ptr<datasets::Hoi4dReader>* holder) {
  if (files.empty()) return Status::Ok();
  PN4D_RETURN_IF_ERROR(
      datasets::Hoi4dReader::Open(std::vector<std::string>(files.begin(), files.end()), holder)
          .WithContext("data.hoi4d." + field));
  for (int64_t i = 0; i < (*holder)->num_episodes(); ++i) {
    datasets::Episode e;
    PN4D_RETURN_IF_ERROR((*holder)->Read(i, &e).WithContext("data.hoi4d." + field));
    out->push_back(std::move(e));
  }
  if (keep) *keep = holder->get();
  return Status::Ok();
}

}  // namespace

Status LoadSplits(const proto::DataConfig& config, int model_points, int threads,
                  const std::function<void(int64_t, int64_t)>& progress, DataSplits* splits) {
  DataSplits out;
  if (config.has_synth4d()) {
    PN4D_RETURN_IF_ERROR(GenerateSynth4D(config.synth4d(), model_points, threads, progress, &out));
  } else {
    const auto& h = config.hoi4d();
    std::unique_ptr<datasets::Hoi4dReader> train, val, test;
    datasets::Hoi4dReader* first = nullptr;
    PN4D_RETURN_IF_ERROR(ReadHoi4d(h.train_files(), "train_files", &out.train, &first, &train));
    PN4D_RETURN_IF_ERROR(ReadHoi4d(h.val_files(), "val_files", &out.val, nullptr, &val));
    PN4D_RETURN_IF_ERROR(ReadHoi4d(h.test_files(), "test_files", &out.test, nullptr, &test));
    out.classes = first->classes();
    // Class counts over every split: a label may be absent from one of them.
    out.action_classes = first->num_action_classes();
    out.clip_classes = first->num_clip_classes();
    out.point_classes = first->num_point_classes();
    for (const auto* r : {val.get(), test.get()}) {
      if (!r) continue;
      out.action_classes = std::max(out.action_classes, r->num_action_classes());
      out.clip_classes = std::max(out.clip_classes, r->num_clip_classes());
      out.point_classes = std::max(out.point_classes, r->num_point_classes());
    }
    out.description = "hoi4d " + std::to_string(out.train.size()) + "/" +
                      std::to_string(out.val.size()) + "/" + std::to_string(out.test.size()) +
                      " episodes (train/val/test)";
  }
  *splits = std::move(out);
  return Status::Ok();
}

}  // namespace pn4d::train
