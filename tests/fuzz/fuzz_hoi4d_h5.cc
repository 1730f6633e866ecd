// libFuzzer harness: an HDF5 file's bytes through the HOI4D-layout reader
// (open with every shape and label check, then every episode read).
#include <cstdint>
#include <memory>

#include "datasets/hoi4d_h5.h"
#include "tests/fuzz/fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static pn4d::fuzz::ScratchFile scratch("h5");
  std::unique_ptr<pn4d::datasets::Hoi4dReader> reader;
  if (!pn4d::datasets::Hoi4dReader::Open(scratch.Write(data, size), &reader).ok()) return 0;
  pn4d::datasets::Episode episode;
  for (int64_t i = 0; i < reader->num_episodes() && i < 8; ++i) {
    if (!reader->Read(i, &episode).ok()) break;
  }
  return 0;
}
