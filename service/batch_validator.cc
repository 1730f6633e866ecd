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
  if (req.source() != msg::BATCH_SOURCE_REQUEST && req.source() != msg::BATCH_SOURCE_STORE) {
    return Status::InvalidArgument("source " + std::to_string(req.source()) +
                                   ", expected BATCH_SOURCE_REQUEST (0) or BATCH_SOURCE_STORE (1)");
  }
  if (req.source() == msg::BATCH_SOURCE_STORE) {
    if (!req.frames().empty()) {
      return Status::InvalidArgument(
          "a BATCH_SOURCE_STORE request names a stream and a range; it carries no frames (it "
          "has " +
          std::to_string(req.frames().size()) + ")");
    }
    if (req.stream_id().empty()) {
      return Status::InvalidArgument("a BATCH_SOURCE_STORE request has no stream_id");
    }
    PN4D_RETURN_IF_ERROR(ValidateStreamId(req.stream_id(), limits.frame));
    if (req.range() == msg::BATCH_RANGE_SEQ) {
      if (req.last_seq() < req.first_seq()) {
        return Status::InvalidArgument("seq range " + std::to_string(req.first_seq()) + ".." +
                                       std::to_string(req.last_seq()) +
                                       " is empty: expected first_seq <= last_seq");
      }
    } else if (req.range() == msg::BATCH_RANGE_STAMP) {
      if (req.last_stamp_ns() < req.first_stamp_ns()) {
        return Status::InvalidArgument("source stamp range " +
                                       std::to_string(req.first_stamp_ns()) + ".." +
                                       std::to_string(req.last_stamp_ns()) +
                                       " ns is empty: expected first_stamp_ns <= last_stamp_ns");
      }
    } else {
      return Status::InvalidArgument("range " + std::to_string(req.range()) +
                                     ", expected BATCH_RANGE_SEQ (0) or BATCH_RANGE_STAMP (1)");
    }
    return Status::Ok();
  }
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
