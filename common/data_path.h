// Where pn4d finds the data files it ships: model presets
// (config/models/<name>.textproto), DDS profiles (config/dds/) and trained
// models (models/). Each root of the search path holds that tree; a file is
// looked up as <root>/<relative path>, in this order:
//  1. the roots given by a flag (`pn4d --data-dir`, `pn4d-train --data-dir`),
//  2. the roots in $PN4D_DATA_PATH (':'-separated),
//  3. the install prefix, <prefix>/share/pn4d (`cmake --install`), as set at
//     configure time and as found relative to the running binary
//     (<bin>/../share/pn4d), so that a relocated install works too,
//  4. the source tree: the nearest ancestor of the running binary's folder
//     (build/bin inside a checkout) that holds config/models,
//  5. the current directory.
// No path is compiled into the libraries but the install prefix.
// SetDataDirs is for main() before other threads start; the lookups are
// thread-safe after that.
#pragma once

#include <string>
#include <vector>

namespace pn4d {

// Roots searched first (step 1), in order. Replaces earlier flag roots.
void SetDataDirs(std::vector<std::string> dirs);

// Every root in search order, duplicates removed.
std::vector<std::string> DataSearchPath();

// The first existing <root>/<relative>, or "" when no root has it.
std::string FindDataFile(const std::string& relative);

// `path` itself when it is absolute or names a file from the current
// directory; otherwise the first <root>/<path> on the search path, or
// `path` unchanged when none has it (so the caller's error names it). For
// config fields such as serve.textproto's "models/..." that an installed
// daemon must find wherever it is started.
std::string ResolveDataFile(const std::string& path);

// The search path as one line for error messages ("a:b:c").
std::string DescribeDataSearchPath();

}  // namespace pn4d
