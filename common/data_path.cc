#include "common/data_path.h"

#include <cstdlib>
#include <filesystem>
#include <system_error>

namespace pn4d {
namespace {

namespace fs = std::filesystem;

std::vector<std::string>& FlagDirs() {
  static std::vector<std::string> dirs;
  return dirs;
}

fs::path ExecutableDir() {
  std::error_code ec;
  fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  return ec ? fs::path() : exe.parent_path();
}

// The checkout a binary was built in: build/bin (or any folder below the
// source tree) has the tree as an ancestor, marked by config/models.
fs::path SourceTreeOf(const fs::path& dir) {
  for (fs::path p = dir; !p.empty(); p = p.parent_path()) {
    std::error_code ec;
    if (fs::is_directory(p / "config/models", ec)) return p;
    if (p == p.root_path()) break;
  }
  return {};
}

}  // namespace

void SetDataDirs(std::vector<std::string> dirs) { FlagDirs() = std::move(dirs); }

std::vector<std::string> DataSearchPath() {
  std::vector<std::string> roots = FlagDirs();
  if (const char* env = std::getenv("PN4D_DATA_PATH")) {
    std::string list = env;
    for (size_t start = 0; start <= list.size();) {
      size_t end = list.find(':', start);
      if (end == std::string::npos) end = list.size();
      if (end > start) roots.push_back(list.substr(start, end - start));
      start = end + 1;
    }
  }
  roots.push_back(PN4D_INSTALL_DATADIR);
  const fs::path exe_dir = ExecutableDir();
  if (!exe_dir.empty()) {
    roots.push_back((exe_dir.parent_path() / "share/pn4d").string());
    const fs::path tree = SourceTreeOf(exe_dir);
    if (!tree.empty()) roots.push_back(tree.string());
  }
  roots.push_back(".");
  std::vector<std::string> unique;
  for (auto& r : roots) {
    bool seen = false;
    for (const auto& u : unique) seen = seen || u == r;
    if (!seen) unique.push_back(std::move(r));
  }
  return unique;
}

std::string FindDataFile(const std::string& relative) {
  for (const std::string& root : DataSearchPath()) {
    const fs::path p = fs::path(root) / relative;
    std::error_code ec;
    if (fs::is_regular_file(p, ec)) return p.string();
  }
  return "";
}

std::string ResolveDataFile(const std::string& path) {
  std::error_code ec;
  if (path.empty() || fs::path(path).is_absolute() || fs::exists(path, ec)) return path;
  const std::string found = FindDataFile(path);
  return found.empty() ? path : found;
}

std::string DescribeDataSearchPath() {
  std::string out;
  for (const std::string& root : DataSearchPath()) out += (out.empty() ? "" : ":") + root;
  return out;
}

}  // namespace pn4d
