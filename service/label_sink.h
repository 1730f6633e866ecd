// LabelSink: where the pipeline sends every FrameLabels it produces (the DDS
// labels writer in the daemon). Publish is called from many worker threads
// and DDS callback threads at once, so implementations must be thread-safe.
#pragma once

#include "pn4d_labels.h"

namespace pn4d::service {

class LabelSink {
 public:
  virtual ~LabelSink() = default;
  // Returns false when the label could not be sent (counted by the caller).
  virtual bool PublishLabel(const msg::FrameLabels& label) = 0;
  // The stream will get no further label (end of session): implementations
  // may release per-stream resources (the DDS instance).
  virtual void StreamEnded(const std::string& /*stream_id*/) {}
};

}  // namespace pn4d::service
