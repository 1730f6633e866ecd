// pn4d init-model: writes a randomly initialised model file for a preset,
// for tests, benchmarks and service bring-up before a trained model exists.
#include <iostream>

#include "cli/commands.h"
#include "engine/model_file.h"
#include "engine/random_model.h"

namespace pn4d::cli {
namespace {

struct InitModelArgs {
  std::string preset = "small";
  std::string out;
  uint64_t seed = 1;
  std::string direction = "causal";
};

Registration reg([](CLI::App& app) {
  auto args = std::make_shared<InitModelArgs>();
  CLI::App* cmd = app.add_subcommand(
      "init-model", "Write an untrained (randomly initialised) model file for a preset");
  cmd->add_option("--preset", args->preset, "Preset name (config/models/<name>.textproto) or path")
      ->capture_default_str();
  cmd->add_option("--out", args->out, "Output model file")->required();
  cmd->add_option("--seed", args->seed, "Initialisation seed")->capture_default_str();
  cmd->add_option("--direction", args->direction, "causal (online) or bidirectional (offline)")
      ->check(CLI::IsMember({"causal", "bidirectional"}))
      ->capture_default_str();
  cmd->callback([args]() {
    ModelConfig config;
    Status s = LoadPreset(args->preset, &config);
    if (s.ok()) {
      config.set_direction(args->direction == "causal" ? proto::DIRECTION_CAUSAL
                                                       : proto::DIRECTION_BIDIRECTIONAL);
      s = WriteModelFile(args->out, RandomModelFile(config, args->seed));
    }
    if (!s.ok()) {
      std::cerr << "pn4d init-model: " << s.ToString() << "\n";
      SetExitCode(1);
      return;
    }
    std::cout << "wrote " << args->out << " (preset " << config.name() << ", " << args->direction
              << ", untrained)\n";
  });
});

}  // namespace
}  // namespace pn4d::cli
