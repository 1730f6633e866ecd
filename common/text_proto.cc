#include "common/text_proto.h"

#include <google/protobuf/io/tokenizer.h>
#include <google/protobuf/text_format.h>

#include <fstream>
#include <sstream>

namespace pn4d {
namespace {

// Keeps the first error: later ones are usually consequences of it.
class FirstError : public google::protobuf::io::ErrorCollector {
 public:
  void AddError(int line, google::protobuf::io::ColumnNumber column,
                const std::string& message) override {
    if (first_.empty()) {
      first_ = "line " + std::to_string(line + 1) + ", column " + std::to_string(column + 1) +
               ": " + message;
    }
  }
  const std::string& first() const { return first_; }

 private:
  std::string first_;
};

}  // namespace

Status ParseTextProto(const std::string& text, const std::string& origin,
                      google::protobuf::Message* out) {
  FirstError errors;
  google::protobuf::TextFormat::Parser parser;
  parser.RecordErrorsTo(&errors);
  if (!parser.ParseFromString(text, out)) {
    return Status::InvalidArgument(origin + ": " + errors.first());
  }
  return Status::Ok();
}

Status ReadTextFile(const std::string& path, const std::string& what, std::string* out) {
  std::ifstream in(path);
  if (!in) return Status::NotFound(what + " '" + path + "': cannot be opened");
  std::stringstream ss;
  ss << in.rdbuf();
  *out = ss.str();
  return Status::Ok();
}

}  // namespace pn4d
