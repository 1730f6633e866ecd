// libFuzzer harnesses: the three protobuf text-format configs, each through
// its own parse, defaults and validation (the model preset, pn4d-serve's
// config and pn4d-train's config). PN4D_FUZZ_CONFIG picks which; one source
// for the three, as they differ only in the call.
#include <cstdint>
#include <string>

#include "engine/model_config.h"
#include "service/serve_config.h"
#include "train/train_config.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
#if PN4D_FUZZ_CONFIG == 1
  pn4d::ModelConfig config;
  (void)pn4d::ParseConfigText(text, "fuzz input", &config);
#elif PN4D_FUZZ_CONFIG == 2
  pn4d::proto::ServeConfig config;
  if (!pn4d::service::ParseServeConfig(text, "fuzz input", &config).ok()) return 0;
  pn4d::service::FillServeDefaults(&config);
  (void)pn4d::service::ValidateServeConfig(config);
#elif PN4D_FUZZ_CONFIG == 3
  pn4d::train::TrainConfig config;
  if (!pn4d::train::ParseTrainConfig(text, "fuzz input", &config).ok()) return 0;
  (void)pn4d::train::ValidateTrainConfig(config);
#else
#error "PN4D_FUZZ_CONFIG must be 1 (model), 2 (serve) or 3 (train)"
#endif
  return 0;
}
