// libFuzzer harness: a model file's bytes through the loader pn4d-serve and
// pn4d infer use: parse, version and end marker, config and tensor checks,
// then the model built on them and a session sized from its config.
#include <cstdint>
#include <memory>
#include <string>

#include "engine/model.h"
#include "engine/model_file.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  pn4d::proto::ModelFile file;
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  if (!pn4d::ParseModelFile(bytes, "fuzz input", &file).ok()) return 0;
  std::unique_ptr<pn4d::Model> model;
  if (!pn4d::Model::FromModelFile(file, &model).ok()) return 0;
  (void)model->NewSession(1);
  return 0;
}
