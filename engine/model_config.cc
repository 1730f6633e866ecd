#include "engine/model_config.h"

#include <cmath>
#include <filesystem>

#include "common/data_path.h"
#include "common/text_proto.h"

namespace pn4d {

int DInner(const ModelConfig& c) { return c.mamba().expand() * c.d_model(); }
int DtRank(const ModelConfig& c) {
  return c.mamba().dt_rank() > 0 ? c.mamba().dt_rank() : (c.d_model() + 15) / 16;
}
int AttnInner(const ModelConfig& c) { return c.attention().num_heads() * c.attention().head_dim(); }
bool ClipPoolsMax(const ModelConfig& c) {
  return c.heads().action_rec_pool() == proto::CLIP_POOL_MEAN_MAX;
}
int ClipPoolDim(const ModelConfig& c) { return (ClipPoolsMax(c) ? 2 : 1) * c.d_model(); }
int SaOutDim(const ModelConfig& c, int level) {
  const auto& mlp = c.sa(level).mlp();
  return mlp.empty() ? SaInDim(c, level) : mlp[mlp.size() - 1];
}
int SaInDim(const ModelConfig& c, int level) { return level == 0 ? 3 : 3 + SaOutDim(c, level - 1); }
int GlobalFeatureDim(const ModelConfig& c) { return SaOutDim(c, c.sa_size() - 1); }
bool HasFrameProjection(const ModelConfig& c) { return GlobalFeatureDim(c) != c.d_model(); }
int FpOutDim(const ModelConfig& c) {
  if (c.fp_size() == 0) return 0;
  const auto& mlp = c.fp(c.fp_size() - 1).mlp();
  return mlp[mlp.size() - 1];
}

void FillConfigDefaults(ModelConfig* c) {
  if (c->mamba().d_state() == 0) c->mutable_mamba()->set_d_state(16);
  if (c->mamba().d_conv() == 0) c->mutable_mamba()->set_d_conv(4);
  if (c->mamba().expand() == 0) c->mutable_mamba()->set_expand(2);
  if (c->norm_eps() == 0.f) c->set_norm_eps(1e-5f);
  if (c->bn_eps() == 0.f) c->set_bn_eps(1e-5f);
  if (c->heads().sem_seg_hidden() == 0) c->mutable_heads()->set_sem_seg_hidden(128);
}

Status ValidateConfig(const ModelConfig& c) {
  auto bad = [](const std::string& field, const std::string& expected, const std::string& got) {
    return Status::InvalidArgument("config field '" + field + "': expected " + expected + ", got " +
                                   got);
  };
  if (c.num_points() < 1) return bad("num_points", ">= 1", std::to_string(c.num_points()));
  if (c.sa_size() < 1) return bad("sa", "at least one set-abstraction level", "none");
  for (int i = 0; i < c.sa_size(); ++i) {
    const auto& sa = c.sa(i);
    std::string f = "sa[" + std::to_string(i) + "]";
    bool last = i == c.sa_size() - 1;
    if (sa.global() != last) {
      return bad(f + ".global", last ? "true (the last level is global)" : "false",
                 sa.global() ? "true" : "false");
    }
    if (sa.mlp_size() < 1) return bad(f + ".mlp", "at least one width", "none");
    for (int j = 0; j < sa.mlp_size(); ++j) {
      if (sa.mlp(j) < 1) {
        return bad(f + ".mlp[" + std::to_string(j) + "]", ">= 1", std::to_string(sa.mlp(j)));
      }
    }
    if (!sa.global()) {
      int prev = i == 0 ? c.num_points() : c.sa(i - 1).npoint();
      if (sa.npoint() < 1 || sa.npoint() > prev) {
        return bad(f + ".npoint", "1.." + std::to_string(prev) + " (the points of the level below)",
                   std::to_string(sa.npoint()));
      }
      if (sa.nsample() < 1) return bad(f + ".nsample", ">= 1", std::to_string(sa.nsample()));
      if (!(sa.radius() > 0.f) || !std::isfinite(sa.radius())) {
        return bad(f + ".radius", "a finite value > 0", std::to_string(sa.radius()));
      }
    }
  }
  if (c.d_model() < 1) return bad("d_model", ">= 1", std::to_string(c.d_model()));
  for (size_t i = 0; i < c.layers().size(); ++i) {
    char l = c.layers()[i];
    if (l != 'M' && l != 'T') {
      return bad("layers", "a string over {M, T}",
                 "'" + c.layers() + "' (character " + std::to_string(i) + ")");
    }
  }
  bool has_m = c.layers().find('M') != std::string::npos;
  bool has_t = c.layers().find('T') != std::string::npos;
  if (has_m) {
    if (c.mamba().d_state() < 1)
      return bad("mamba.d_state", ">= 1", std::to_string(c.mamba().d_state()));
    if (c.mamba().d_conv() < 1)
      return bad("mamba.d_conv", ">= 1", std::to_string(c.mamba().d_conv()));
    if (c.mamba().expand() < 1)
      return bad("mamba.expand", ">= 1", std::to_string(c.mamba().expand()));
    if (c.mamba().dt_rank() < 0)
      return bad("mamba.dt_rank", ">= 0", std::to_string(c.mamba().dt_rank()));
  }
  if (has_t) {
    const auto& a = c.attention();
    if (a.num_heads() < 1) return bad("attention.num_heads", ">= 1", std::to_string(a.num_heads()));
    if (a.head_dim() < 1) return bad("attention.head_dim", ">= 1", std::to_string(a.head_dim()));
    if (a.ffn_dim() < 1) return bad("attention.ffn_dim", ">= 1", std::to_string(a.ffn_dim()));
    if (a.window() < 1) return bad("attention.window", ">= 1", std::to_string(a.window()));
  }
  const auto& h = c.heads();
  if (h.action_seg_classes() < 0)
    return bad("heads.action_seg_classes", ">= 0", std::to_string(h.action_seg_classes()));
  if (h.action_rec_classes() < 0)
    return bad("heads.action_rec_classes", ">= 0", std::to_string(h.action_rec_classes()));
  if (h.sem_seg_classes() < 0)
    return bad("heads.sem_seg_classes", ">= 0", std::to_string(h.sem_seg_classes()));
  if (h.action_seg_classes() == 0 && h.action_rec_classes() == 0 && h.sem_seg_classes() == 0) {
    return bad("heads", "at least one head with classes > 0", "none");
  }
  if (h.sem_seg_classes() > 0) {
    if (c.fp_size() != c.sa_size()) {
      return bad("fp", std::to_string(c.sa_size()) + " levels (one per SA level) for sem_seg",
                 std::to_string(c.fp_size()));
    }
    if (h.sem_seg_hidden() < 1)
      return bad("heads.sem_seg_hidden", ">= 1", std::to_string(h.sem_seg_hidden()));
  } else if (c.fp_size() != 0 && c.fp_size() != c.sa_size()) {
    return bad("fp", "0 or " + std::to_string(c.sa_size()) + " levels",
               std::to_string(c.fp_size()));
  }
  for (int i = 0; i < c.fp_size(); ++i) {
    if (c.fp(i).mlp_size() < 1)
      return bad("fp[" + std::to_string(i) + "].mlp", "at least one width", "none");
    for (int j = 0; j < c.fp(i).mlp_size(); ++j) {
      if (c.fp(i).mlp(j) < 1)
        return bad("fp[" + std::to_string(i) + "].mlp[" + std::to_string(j) + "]", ">= 1",
                   std::to_string(c.fp(i).mlp(j)));
    }
  }
  if (!(c.norm_eps() > 0.f)) return bad("norm_eps", "> 0", std::to_string(c.norm_eps()));
  if (!(c.bn_eps() > 0.f)) return bad("bn_eps", "> 0", std::to_string(c.bn_eps()));
  return Status::Ok();
}

Status ParseConfigText(const std::string& text, const std::string& origin, ModelConfig* config) {
  ModelConfig parsed;
  PN4D_RETURN_IF_ERROR(ParseTextProto(text, origin, &parsed));
  FillConfigDefaults(&parsed);
  PN4D_RETURN_IF_ERROR(ValidateConfig(parsed).WithContext(origin));
  *config = parsed;
  return Status::Ok();
}

Status LoadConfigText(const std::string& path, ModelConfig* config) {
  std::string text;
  PN4D_RETURN_IF_ERROR(ReadTextFile(path, "model config", &text));
  return ParseConfigText(text, path, config);
}

Status LoadPreset(const std::string& name, ModelConfig* config) {
  const std::string found = FindDataFile("config/models/" + name + ".textproto");
  if (!found.empty()) return LoadConfigText(found, config);
  if (std::filesystem::exists(name)) return LoadConfigText(name, config);
  return Status::NotFound("model preset '" + name + "': expected config/models/" + name +
                          ".textproto under one of " + DescribeDataSearchPath() +
                          " (--data-dir or PN4D_DATA_PATH add roots), or a path to a file");
}

double ExtractorFlopsPerFrame(const ModelConfig& c) {
  double macs = 0;
  int64_t points = c.num_points();
  for (int i = 0; i < c.sa_size(); ++i) {
    const auto& sa = c.sa(i);
    int64_t rows = sa.global() ? points : int64_t(sa.npoint()) * sa.nsample();
    int64_t in = SaInDim(c, i);
    for (int j = 0; j < sa.mlp_size(); ++j) {
      const int w = sa.mlp(j);
      if (j == 0 && !sa.global()) {
        // Split as the engine runs it (docs/design/engine.md): once per
        // source point, plus the xyz part once per centroid.
        macs += double(points) * in * w + double(sa.npoint()) * 3 * w;
      } else {
        macs += double(rows) * in * w;
      }
      in = w;
    }
    if (!sa.global()) {
      macs += double(points) * sa.npoint();  // FPS distance updates
      macs += double(points) * sa.npoint();  // ball query distances
      points = sa.npoint();
    }
  }
  if (HasFrameProjection(c)) macs += double(GlobalFeatureDim(c)) * c.d_model();
  return 2.0 * macs;
}

double TemporalFlopsPerFrame(const ModelConfig& c) {
  double macs = 0;
  const double d = c.d_model(), di = DInner(c), ds = c.mamba().d_state(), dc = c.mamba().d_conv();
  const double r = DtRank(c);
  for (char l : c.layers()) {
    if (l == 'M') {
      macs += d * 2 * di + di * dc + di * (r + 2 * ds) + r * di + 3 * di * ds + di * d;
    } else {
      const double inner = AttnInner(c), f = c.attention().ffn_dim(), w = c.attention().window();
      macs += d * 3 * inner + 2 * w * inner + inner * d + 2 * d * f;
    }
  }
  const auto& h = c.heads();
  macs += d * h.action_seg_classes() + ClipPoolDim(c) * h.action_rec_classes();
  return 2.0 * macs;
}

double OnlineFlopsPerFrame(const ModelConfig& c) {
  return ExtractorFlopsPerFrame(c) + TemporalFlopsPerFrame(c);
}

uint64_t ConfigFingerprint(const ModelConfig& c) {
  std::string bytes;
  ModelConfig copy = c;
  copy.clear_name();
  copy.SerializeToString(&bytes);
  uint64_t h = 1469598103934665603ull;  // FNV-1a
  for (unsigned char ch : bytes) {
    h ^= ch;
    h *= 1099511628211ull;
  }
  return h;
}

std::string ShapeString(const std::vector<int64_t>& shape) {
  std::string s = "[";
  for (size_t i = 0; i < shape.size(); ++i) s += (i ? ", " : "") + std::to_string(shape[i]);
  return s + "]";
}

std::vector<std::string> HeadNames(const ModelConfig& c) {
  std::vector<std::string> out;
  if (c.heads().action_seg_classes() > 0) out.push_back("action_seg");
  if (c.heads().action_rec_classes() > 0) out.push_back("action_rec");
  if (c.heads().sem_seg_classes() > 0) out.push_back("sem_seg");
  return out;
}

}  // namespace pn4d
