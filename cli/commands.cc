#include "cli/commands.h"

namespace pn4d::cli {

std::vector<Register>& Registry() {
  static std::vector<Register> registry;
  return registry;
}

namespace {
int exit_code = 0;
}

void SetExitCode(int code) { exit_code = code; }
int ExitCode() { return exit_code; }

}  // namespace pn4d::cli
