// Subcommand registration for the pn4d binary. A command file defines a
// static pn4d::cli::Registration that adds its CLI::App subcommand; the
// callback it sets stores the process exit code with SetExitCode.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <vector>

namespace pn4d::cli {

using Register = std::function<void(CLI::App&)>;

std::vector<Register>& Registry();

struct Registration {
  explicit Registration(Register r) { Registry().push_back(std::move(r)); }
};

void SetExitCode(int code);
int ExitCode();

}  // namespace pn4d::cli
