// Test helper: runs the real pn4d-serve binary as a child process (inside
// the test's private network namespace) and stops it with a signal, the way
// an operator or an orchestrator would. Not thread-safe; one per test.
#pragma once

#include <sys/types.h>

#include <string>
#include <vector>

namespace pn4d::service::testing {

class ServeProcess {
 public:
  // Starts PN4D_SERVE_BIN with `args`; its output goes to `log_path`.
  ServeProcess(const std::vector<std::string>& args, const std::string& log_path);
  // Starts `binary` instead.
  ServeProcess(const std::string& binary, const std::vector<std::string>& args,
               const std::string& log_path);
  ~ServeProcess();

  bool running();
  // Sends `sig` and waits up to `timeout_ms`; returns the exit code, or -1
  // (killed, or still running and then killed).
  int Stop(int sig, int timeout_ms);
  std::string Log() const;
  // Exit code once running() has seen the process end (-1 before, or if killed).
  int exit_code() const { return exit_code_; }
  pid_t pid() const { return pid_; }

 private:
  pid_t pid_ = -1;
  int exit_code_ = -1;
  std::string log_path_;
};

// Runs `argv` (argv[0] the binary) to completion with its output in
// `log_path`; returns its exit code, or -1 when killed after `timeout_ms`.
int RunToExit(const std::vector<std::string>& argv, const std::string& log_path, int timeout_ms);

std::string ReadFile(const std::string& path);

// The pn4d-serve binary the tests run (PN4D_SERVE_BIN).
std::string ServeBinary();

// A DDS domain id unlikely to be shared with a test running beside this one
// (shared-memory discovery is not confined by the network namespace).
int TestDomain();

std::string ProfilesFile();

}  // namespace pn4d::service::testing
