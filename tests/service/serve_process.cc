#include "tests/service/serve_process.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <sstream>
#include <thread>

namespace pn4d::service::testing {

ServeProcess::ServeProcess(const std::vector<std::string>& args, const std::string& log_path)
    : ServeProcess(PN4D_SERVE_BIN, args, log_path) {}

ServeProcess::ServeProcess(const std::string& binary, const std::vector<std::string>& args,
                           const std::string& log_path)
    : log_path_(log_path) {
  std::vector<std::string> argv_s = {binary};
  argv_s.insert(argv_s.end(), args.begin(), args.end());
  // Truncated here, not in the child: a caller that polls Log() for a line
  // must never read a previous run's log before the child has opened it.
  const int fd = open(log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  pid_ = fork();
  if (pid_ == 0) {
    // A test that aborts (a sanitizer report, a crash) runs no destructor:
    // without this its daemons outlive it, still serving its DDS domain.
    prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (fd >= 0) {
      dup2(fd, 1);
      dup2(fd, 2);
    }
    std::vector<char*> argv;
    for (auto& a : argv_s) argv.push_back(a.data());
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  if (fd >= 0) close(fd);
}

ServeProcess::~ServeProcess() {
  if (pid_ > 0) Stop(SIGKILL, 2000);
}

bool ServeProcess::running() {
  if (pid_ <= 0) return false;
  int status;
  const pid_t r = waitpid(pid_, &status, WNOHANG);
  if (r == pid_) {
    pid_ = -1;
    exit_code_ = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    return false;
  }
  return true;
}

int ServeProcess::Stop(int sig, int timeout_ms) {
  if (pid_ <= 0) return -1;
  kill(pid_, sig);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  int status = 0;
  while (std::chrono::steady_clock::now() < deadline) {
    const pid_t r = waitpid(pid_, &status, WNOHANG);
    if (r == pid_) {
      pid_ = -1;
      return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  kill(pid_, SIGKILL);
  waitpid(pid_, &status, 0);
  pid_ = -1;
  return -1;
}

std::string ServeProcess::Log() const {
  std::ifstream in(log_path_);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

int RunToExit(const std::vector<std::string>& argv, const std::string& log_path, int timeout_ms) {
  ServeProcess p(argv[0], std::vector<std::string>(argv.begin() + 1, argv.end()), log_path);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  while (p.running()) {
    if (std::chrono::steady_clock::now() > deadline) return p.Stop(SIGKILL, 2000);
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return p.exit_code();
}

std::string ReadFile(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

int TestDomain() { return 1 + static_cast<int>(getpid() % 200); }

std::string ProfilesFile() {
  return std::string(PN4D_SOURCE_DIR) + "/config/dds/pn4d_profiles.xml";
}

std::string ServeBinary() { return PN4D_SERVE_BIN; }

}  // namespace pn4d::service::testing
