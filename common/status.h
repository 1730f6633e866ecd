// Status: the outcome of an operation that can fail because of its input.
// A Status is a value: ok, or a code and one message that says what was
// wrong, where, and what was expected. Const methods are safe to call from
// any thread.
#pragma once

#include <string>
#include <utility>

namespace pn4d {

class Status {
 public:
  enum class Code { kOk, kInvalidArgument, kNotFound, kCorrupt, kIoError, kUnsupported };

  Status() = default;
  static Status Ok() { return Status(); }
  static Status InvalidArgument(std::string msg) {
    return Status(Code::kInvalidArgument, std::move(msg));
  }
  static Status NotFound(std::string msg) { return Status(Code::kNotFound, std::move(msg)); }
  static Status Corrupt(std::string msg) { return Status(Code::kCorrupt, std::move(msg)); }
  static Status IoError(std::string msg) { return Status(Code::kIoError, std::move(msg)); }
  static Status Unsupported(std::string msg) { return Status(Code::kUnsupported, std::move(msg)); }

  bool ok() const { return code_ == Code::kOk; }
  Code code() const { return code_; }
  const std::string& message() const { return message_; }
  std::string ToString() const;

  // Prefixes the message with context, e.g. the file the error came from.
  Status WithContext(const std::string& context) const {
    if (ok()) return *this;
    return Status(code_, context + ": " + message_);
  }

 private:
  Status(Code code, std::string msg) : code_(code), message_(std::move(msg)) {}
  Code code_ = Code::kOk;
  std::string message_;
};

inline std::string Status::ToString() const {
  switch (code_) {
    case Code::kOk:
      return "OK";
    case Code::kInvalidArgument:
      return "invalid argument: " + message_;
    case Code::kNotFound:
      return "not found: " + message_;
    case Code::kCorrupt:
      return "corrupt: " + message_;
    case Code::kIoError:
      return "I/O error: " + message_;
    case Code::kUnsupported:
      return "unsupported: " + message_;
  }
  return message_;
}

}  // namespace pn4d

#define PN4D_RETURN_IF_ERROR(expr)               \
  do {                                           \
    ::pn4d::Status _pn4d_status = (expr);        \
    if (!_pn4d_status.ok()) return _pn4d_status; \
  } while (0)
