#include "service/batch_validator.h"

namespace pn4d::service {

Status ValidateBatchRequest(const msg::BatchRequest& req, const BatchLimits& limits) {
  auto id = [](const std::string& value, const char* field) {
    if (value.size() > static_cast<size_t>(kMaxBatchIdBytes)) {
      return Status::InvalidArgument(std::string(field) + " has " + std::to_string(value.size()) +
                                     " bytes, expected at most " +
                                     std::to_string(kMaxBatchIdBytes));
    }
    return Status::Ok();
  };
  if (req.request_id().empty()) return Status::InvalidArgument("request_id is empty");
  PN4D_RETURN_IF_ERROR(id(req.request_id(), "request_id"));
  PN4D_RETURN_IF_ERROR(id(req.client_id(), "client_id"));
  if (!req.frames().empty()) {
    if (req.frames().size() > static_cast<size_t>(limits.max_frames)) {
      return Status::InvalidArgument("request has " + std::to_string(req.frames().size()) +
                                     " frames, expected at most " +
                                     std::to_string(limits.max_frames) + " (batch.max_frames)");
    }
    uint64_t total = 0;
    for (size_t i = 0; i < req.frames().size(); ++i) {
      const auto& f = req.frames()[i];
      PN4D_RETURN_IF_ERROR(ValidatePoints(f.xyz().data(), f.xyz().size(), limits.frame)
                               .WithContext("frame " + std::to_string(i)));
      total += f.xyz().size() / 3;
    }
    if (total > static_cast<uint64_t>(limits.max_total_points)) {
      return Status::InvalidArgument(
          "request has " + std::to_string(total) + " points in all, expected at most " +
          std::to_string(limits.max_total_points) + " (batch.max_total_points)");
    }
    return Status::Ok();
  }
  if (req.stream_id().empty()) {
    return Status::InvalidArgument("request has neither frames nor a stream_id");
  }
  PN4D_RETURN_IF_ERROR(ValidateStreamId(req.stream_id(), limits.frame));
  if (req.last_seq() < req.first_seq() ||
      req.last_seq() - req.first_seq() >= static_cast<uint64_t>(limits.max_frames)) {
    return Status::InvalidArgument("seq range " + std::to_string(req.first_seq()) + ".." +
                                   std::to_string(req.last_seq()) + " is empty or longer than " +
                                   std::to_string(limits.max_frames) +
                                   " frames (batch.max_frames)");
  }
  return Status::Ok();
}

}  // namespace pn4d::service
