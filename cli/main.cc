// pn4d: the command-line front door. Each subcommand lives in its own file
// and registers itself here.
#include <CLI/CLI.hpp>

#include "cli/commands.h"
#include "common/data_path.h"
#include "common/process_memory.h"

int main(int argc, char** argv) {
  pn4d::KeepFreedMemory();
  CLI::App app{"pn4d: real-time 4D perception (PointNet4D) for robot fleets"};
  app.require_subcommand(1);
  app.set_help_all_flag("--help-all", "Help for every subcommand");
  // An option callback: CLI11 runs it before any subcommand's callback, which
  // is where presets and shipped models are looked up.
  app.add_option_function<std::vector<std::string>>(
      "--data-dir", [](const std::vector<std::string>& dirs) { pn4d::SetDataDirs(dirs); },
      "Folder holding config/models/ and models/, searched before $PN4D_DATA_PATH, the install "
      "prefix and the source tree (repeatable; before the subcommand)");
  for (const auto& reg : pn4d::cli::Registry()) reg(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  return pn4d::cli::ExitCode();
}
