#include "train/train_config.h"

#include <sstream>

#include "common/text_proto.h"

namespace pn4d::train {
namespace {

Status Bad(const std::string& field, const std::string& expected, const std::string& got) {
  return Status::InvalidArgument("train config field '" + field + "': expected " + expected +
                                 ", got " + got);
}

template <typename T>
std::string Str(T v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

}  // namespace

datasets::AugmentOptions AugmentOptionsOf(const proto::AugmentConfig& a) {
  datasets::AugmentOptions o;
  if (a.has_flip_probability()) o.flip_probability = a.flip_probability();
  if (a.has_jitter_sigma()) o.jitter_sigma = a.jitter_sigma();
  if (a.has_jitter_clip()) o.jitter_clip = a.jitter_clip();
  if (a.has_scale_min()) o.scale_min = a.scale_min();
  if (a.has_scale_max()) o.scale_max = a.scale_max();
  if (a.has_time_warp_min()) o.time_warp_min = a.time_warp_min();
  if (a.has_time_warp_max()) o.time_warp_max = a.time_warp_max();
  if (a.has_time_warp_variation()) o.time_warp_variation = a.time_warp_variation();
  return o;
}

void FillTrainDefaults(TrainConfig* c) {
  if (c->model().empty()) c->set_model("tiny");
  auto* o = c->mutable_optim();
  if (o->epochs() == 0) o->set_epochs(20);
  if (o->batch_size() == 0) o->set_batch_size(8);
  if (o->lr() == 0) o->set_lr(1e-3);
  if (o->weight_decay() == 0) o->set_weight_decay(0.05);
  if (o->beta1() == 0) o->set_beta1(0.9);
  if (o->beta2() == 0) o->set_beta2(0.999);
  auto* p = c->mutable_pretrain();
  if (o->smoothing_tau() == 0) o->set_smoothing_tau(4.0);
  if (p->mask_ratio() == 0) p->set_mask_ratio(0.5);
  if (p->tube_length() == 0) p->set_tube_length(4);
  if (p->decoder_layers() == 0) p->set_decoder_layers(4);
  if (p->points_per_frame() == 0) p->set_points_per_frame(64);
  if (c->threads() == 0) c->set_threads(1);
}

Status ValidateTrainConfig(const TrainConfig& c) {
  const auto& o = c.optim();
  if (o.epochs() < 1) return Bad("optim.epochs", ">= 1", Str(o.epochs()));
  if (o.batch_size() < 1) return Bad("optim.batch_size", ">= 1", Str(o.batch_size()));
  if (o.clip_frames() < 0) return Bad("optim.clip_frames", ">= 0", Str(o.clip_frames()));
  if (!(o.lr() > 0)) return Bad("optim.lr", "> 0", Str(o.lr()));
  if (o.min_lr() < 0 || o.min_lr() > o.lr()) return Bad("optim.min_lr", "0..lr", Str(o.min_lr()));
  if (o.weight_decay() < 0) return Bad("optim.weight_decay", ">= 0", Str(o.weight_decay()));
  if (o.warmup_epochs() < 0 || o.warmup_epochs() > o.epochs()) {
    return Bad("optim.warmup_epochs", "0..epochs", Str(o.warmup_epochs()));
  }
  if (o.grad_clip() < 0) return Bad("optim.grad_clip", ">= 0 (0 = off)", Str(o.grad_clip()));
  if (!(o.beta1() > 0 && o.beta1() < 1)) return Bad("optim.beta1", "in (0, 1)", Str(o.beta1()));
  if (!(o.beta2() > 0 && o.beta2() < 1)) return Bad("optim.beta2", "in (0, 1)", Str(o.beta2()));
  if (o.class_weight_power() < 0) {
    return Bad("optim.class_weight_power", ">= 0 (0 = unweighted)", Str(o.class_weight_power()));
  }
  if (!(o.smoothing_weight() >= 0)) {
    return Bad("optim.smoothing_weight", ">= 0 (0 = off)", Str(o.smoothing_weight()));
  }
  if (!(o.smoothing_tau() >= 0)) {
    return Bad("optim.smoothing_tau", ">= 0 (0 = 4)", Str(o.smoothing_tau()));
  }
  if (o.smoothing_reference_frames() < 0) {
    return Bad("optim.smoothing_reference_frames", ">= 0 (0 = the same weight at every length)",
               Str(o.smoothing_reference_frames()));
  }
  if (o.smoothing_weight() > 0 && c.task() != TrainConfig::TASK_ACTION_SEGMENTATION) {
    return Bad("optim.smoothing_weight", "0 unless task is TASK_ACTION_SEGMENTATION",
               Str(o.smoothing_weight()));
  }
  if (!(o.ema_decay() >= 0 && o.ema_decay() < 1)) {
    return Bad("optim.ema_decay", "in [0, 1) (0 = off)", Str(o.ema_decay()));
  }
  const auto& d = c.data();
  const auto& a = d.augmentation();
  if (a.has_flip_probability() && !(a.flip_probability() >= 0 && a.flip_probability() <= 1)) {
    return Bad("data.augmentation.flip_probability", "0..1", Str(a.flip_probability()));
  }
  if (a.has_jitter_sigma() && !(a.jitter_sigma() >= 0)) {
    return Bad("data.augmentation.jitter_sigma", ">= 0 metres (0 = none)", Str(a.jitter_sigma()));
  }
  if (a.has_jitter_clip() && !(a.jitter_clip() >= 0)) {
    return Bad("data.augmentation.jitter_clip", ">= 0 metres", Str(a.jitter_clip()));
  }
  const datasets::AugmentOptions augment = AugmentOptionsOf(a);
  if (!(augment.scale_min > 0 && augment.scale_min <= augment.scale_max)) {
    return Bad("data.augmentation.scale_min, scale_max", "0 < scale_min <= scale_max",
               Str(augment.scale_min) + ", " + Str(augment.scale_max));
  }
  if (augment.time_warp_max > 0 &&
      !(augment.time_warp_min > 0 && augment.time_warp_min <= augment.time_warp_max)) {
    return Bad("data.augmentation.time_warp_min, time_warp_max",
               "0 < time_warp_min <= time_warp_max (unset time_warp_max = no warp)",
               Str(augment.time_warp_min) + ", " + Str(augment.time_warp_max));
  }
  if (!(augment.time_warp_variation >= 0 && augment.time_warp_variation <= 2)) {
    return Bad("data.augmentation.time_warp_variation", "0..2 (a log-speed)",
               Str(augment.time_warp_variation));
  }
  if (d.label_fraction() < 0 || d.label_fraction() > 1) {
    return Bad("data.label_fraction", "0..1 (0 = all labels)", Str(d.label_fraction()));
  }
  if (d.has_synth4d()) {
    const auto& s = d.synth4d();
    if (s.train_episodes() < 1)
      return Bad("data.synth4d.train_episodes", ">= 1", Str(s.train_episodes()));
    if (s.val_episodes() < 1)
      return Bad("data.synth4d.val_episodes", ">= 1", Str(s.val_episodes()));
    if (s.test_episodes() < 0)
      return Bad("data.synth4d.test_episodes", ">= 0", Str(s.test_episodes()));
    if (s.extra_train_episodes() < 0)
      return Bad("data.synth4d.extra_train_episodes", ">= 0", Str(s.extra_train_episodes()));
    if (s.frames() < 0) return Bad("data.synth4d.frames", ">= 0", Str(s.frames()));
    for (int i = 0; i < s.train_frames_size(); ++i) {
      if (s.train_frames(i) < 16) {
        return Bad("data.synth4d.train_frames[" + std::to_string(i) + "]", ">= 16 frames",
                   Str(s.train_frames(i)));
      }
    }
    if (s.points() < 0) return Bad("data.synth4d.points", ">= 0", Str(s.points()));
  } else if (d.has_hoi4d()) {
    if (d.hoi4d().train_files_size() == 0)
      return Bad("data.hoi4d.train_files", "at least one file", "none");
    if (d.hoi4d().val_files_size() == 0)
      return Bad("data.hoi4d.val_files", "at least one file", "none");
  } else {
    return Bad("data", "a source: synth4d { ... } or hoi4d { ... }", "none");
  }
  const auto& p = c.pretrain();
  if (!(p.mask_ratio() > 0 && p.mask_ratio() < 1)) {
    return Bad("pretrain.mask_ratio", "in (0, 1)", Str(p.mask_ratio()));
  }
  if (p.tube_length() < 1) return Bad("pretrain.tube_length", ">= 1", Str(p.tube_length()));
  if (p.decoder_layers() < 1)
    return Bad("pretrain.decoder_layers", ">= 1", Str(p.decoder_layers()));
  if (p.decoder_window() < 0)
    return Bad("pretrain.decoder_window", ">= 0", Str(p.decoder_window()));
  if (p.points_per_frame() < 1)
    return Bad("pretrain.points_per_frame", ">= 1", Str(p.points_per_frame()));
  if (c.threads() < 1) return Bad("threads", ">= 1", Str(c.threads()));
  return Status::Ok();
}

Status ParseTrainConfig(const std::string& text, const std::string& origin, TrainConfig* config) {
  TrainConfig parsed;
  PN4D_RETURN_IF_ERROR(ParseTextProto(text, origin, &parsed));
  FillTrainDefaults(&parsed);
  PN4D_RETURN_IF_ERROR(ValidateTrainConfig(parsed).WithContext(origin));
  *config = parsed;
  return Status::Ok();
}

Status LoadTrainConfig(const std::string& path, TrainConfig* config) {
  std::string text;
  PN4D_RETURN_IF_ERROR(ReadTextFile(path, "train config", &text));
  return ParseTrainConfig(text, path, config);
}

Status ResolveModelConfig(const TrainConfig& c, int action_classes, int clip_classes,
                          int point_classes, ModelConfig* model) {
  ModelConfig m;
  PN4D_RETURN_IF_ERROR(LoadPreset(c.model(), &m).WithContext("train config field 'model'"));
  m.set_direction(c.direction());
  if (c.has_layers()) m.set_layers(c.layers());
  auto* h = m.mutable_heads();
  if (action_classes > 0) h->set_action_seg_classes(action_classes);
  if (clip_classes > 0) h->set_action_rec_classes(clip_classes);
  if (point_classes > 0) h->set_sem_seg_classes(point_classes);
  PN4D_RETURN_IF_ERROR(ValidateConfig(m).WithContext("model '" + c.model() + "' for this run"));
  *model = m;
  return Status::Ok();
}

}  // namespace pn4d::train
