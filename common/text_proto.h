// Reading protobuf text-format files (model presets, training and service
// configs) with errors that name the file, line and column. Stateless and
// thread-safe.
#pragma once

#include <google/protobuf/message.h>

#include <string>

#include "common/status.h"

namespace pn4d {

// Parses `text` into `out`; on a syntax error or unknown field the message
// is "<origin>: line L, column C: <what protobuf said>". `out` is then
// left in an unspecified state.
Status ParseTextProto(const std::string& text, const std::string& origin,
                      google::protobuf::Message* out);

// The whole file at `path`; `what` names it in the error ("model config").
Status ReadTextFile(const std::string& path, const std::string& what, std::string* out);

}  // namespace pn4d
