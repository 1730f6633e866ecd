#include "train/torch_mamba.h"

#include <ATen/ATen.h>

#include <vector>

namespace pn4d::train {
namespace {

// conv -> SiLU -> x_proj -> dt_proj -> selective scan for one direction;
// returns y (before the gate), [B, T, d_inner].
at::Tensor ScanBranch(const ModelConfig& c, const ParamStore& params, const std::string& prefix,
                      const std::string& sfx, const at::Tensor& xs) {
  const int64_t di = DInner(c), ds = c.mamba().d_state(), dc = c.mamba().d_conv();
  const int64_t r = DtRank(c), batch = xs.size(0), steps = xs.size(1);
  // Causal depthwise conv: left-pad by K - 1 so output t sees xs[t-K+1 .. t].
  at::Tensor xt = at::constant_pad_nd(xs.transpose(1, 2), {dc - 1, 0}, 0.0);
  const std::vector<int64_t> one = {1}, zero = {0};
  at::Tensor xc = at::conv1d(xt, params.Get(prefix + ".conv1d" + sfx + ".weight").unsqueeze(1),
                             params.Get(prefix + ".conv1d" + sfx + ".bias"), one, zero, one, di);
  at::Tensor u = at::silu(xc.transpose(1, 2));  // [B, T, di]
  at::Tensor proj = at::linear(u, params.Get(prefix + ".x_proj" + sfx + ".weight"));
  at::Tensor dt_low = proj.narrow(2, 0, r);
  at::Tensor bm = proj.narrow(2, r, ds);
  at::Tensor cm = proj.narrow(2, r + ds, ds);
  at::Tensor dt = at::softplus(at::linear(dt_low, params.Get(prefix + ".dt_proj" + sfx + ".weight"),
                                          params.Get(prefix + ".dt_proj" + sfx + ".bias")),
                               1.0, 20.0);
  at::Tensor a = -at::exp(params.Get(prefix + ".A" + sfx + "_log"));  // [di, ds]
  at::Tensor decay = at::exp(dt.unsqueeze(3) * a);                    // [B, T, di, ds]
  at::Tensor drive = (dt * u).unsqueeze(3) * bm.unsqueeze(2);         // [B, T, di, ds]
  std::vector<at::Tensor> states;
  states.reserve(steps);
  at::Tensor h = at::zeros({batch, di, ds}, xs.options());
  for (int64_t t = 0; t < steps; ++t) {
    h = decay.select(1, t) * h + drive.select(1, t);
    states.push_back(h);
  }
  at::Tensor hs = at::stack(states, 1);  // [B, T, di, ds]
  at::Tensor y = (hs * cm.unsqueeze(2)).sum(3);
  return y + u * params.Get(prefix + ".D" + sfx);
}

}  // namespace

at::Tensor MambaMixer(const ModelConfig& c, const ParamStore& params, const std::string& prefix,
                      const at::Tensor& x, bool bidirectional) {
  const int64_t di = DInner(c);
  at::Tensor xz = at::linear(x, params.Get(prefix + ".in_proj.weight"));
  at::Tensor xs = xz.narrow(2, 0, di);
  at::Tensor z = xz.narrow(2, di, di);
  at::Tensor y = ScanBranch(c, params, prefix, "", xs);
  if (bidirectional) {
    at::Tensor yb = ScanBranch(c, params, prefix, "_b", xs.flip({1})).flip({1});
    y = (y + yb) * 0.5;
  }
  return at::linear(y * at::silu(z), params.Get(prefix + ".out_proj.weight"));
}

}  // namespace pn4d::train
