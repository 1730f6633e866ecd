// The `pn4d monitor` view: one text table per telemetry report, one row per
// stream (label, confidence, latency, drops) under a summary line. Pure
// formatting, safe from any thread.
#pragma once

#include <map>
#include <string>

#include "pn4d_labels.h"
#include "pn4d_telemetry.h"

namespace pn4d::clients {

struct LastLabel {
  std::string action_name;
  int action_label = -1;
  float confidence = 0;
  int status = 0;
};

// `last` holds the latest label seen per stream (may lack some streams).
std::string FormatMonitorTable(const msg::Telemetry& t,
                               const std::map<std::string, LastLabel>& last);

const char* LabelStatusName(int status);

}  // namespace pn4d::clients
