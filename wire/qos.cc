#include "wire/qos.h"

#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>
#include <fastdds/rtps/flowcontrol/FlowControllerDescriptor.hpp>

#include <algorithm>
#include <memory>
#include <string>

namespace pn4d::wire {
namespace dds = eprosima::fastdds::dds;

namespace {

proto::DdsQos Make(bool reliable, int depth, bool transient_local) {
  proto::DdsQos q;
  q.set_reliable(reliable);
  q.set_depth(depth);
  q.set_transient_local(transient_local);
  return q;
}

template <typename Qos>
void Apply(const proto::DdsQos& q, Qos* qos) {
  qos->reliability().kind =
      q.reliable() ? dds::RELIABLE_RELIABILITY_QOS : dds::BEST_EFFORT_RELIABILITY_QOS;
  qos->durability().kind =
      q.transient_local() ? dds::TRANSIENT_LOCAL_DURABILITY_QOS : dds::VOLATILE_DURABILITY_QOS;
  qos->history().kind = dds::KEEP_LAST_HISTORY_QOS;
  qos->history().depth = q.depth();
}

template <typename Qos>
void Limit(int max_instances, int depth, Qos* qos) {
  auto& rl = qos->resource_limits();
  rl.max_instances = max_instances;
  rl.max_samples_per_instance = depth;
  const int64_t total = static_cast<int64_t>(max_instances) * depth;
  rl.max_samples = static_cast<int32_t>(std::min<int64_t>(total, 1 << 30));
  rl.allocated_samples = std::min(rl.max_samples, 64);
}

// The bytes per period that AddFilteredFlowController gives `qos`.
uint32_t FilteredFlowBytes(const dds::DomainParticipantQos& qos) {
  uint32_t smallest = 0;
  const auto& transports = qos.transport();
  if (transports.use_builtin_transports) {
    smallest = eprosima::fastdds::rtps::UDPv4TransportDescriptor().maxMessageSize;
  }
  for (const auto& t : transports.user_transports) {
    if (smallest == 0 || t->max_message_size() < smallest) smallest = t->max_message_size();
  }
  if (smallest == 0) smallest = eprosima::fastdds::rtps::UDPv4TransportDescriptor().maxMessageSize;
  // A transport of small messages still leaves fragments of some size.
  return std::max(smallest, 2 * kFilterInfoRoom) - kFilterInfoRoom;
}

}  // namespace

proto::DdsQos DefaultInputQos() { return Make(false, 5, false); }
proto::DdsQos DefaultLabelsQos() { return Make(true, 32, false); }
proto::DdsQos DefaultTelemetryQos() { return Make(true, 1, true); }
proto::DdsQos DefaultBatchQos() { return Make(true, 8, false); }

Status ValidateQos(const proto::DdsQos& qos, const std::string& field) {
  if (qos.depth() < 1 || qos.depth() > 10000) {
    return Status::InvalidArgument(field + ".depth: " + std::to_string(qos.depth()) +
                                   ", expected 1..10000");
  }
  if (qos.has_nack_suppression_us() &&
      (qos.nack_suppression_us() < 0 || qos.nack_suppression_us() > 1000000)) {
    return Status::InvalidArgument(
        field + ".nack_suppression_us: " + std::to_string(qos.nack_suppression_us()) +
        ", expected 0..1000000 (microseconds)");
  }
  return Status::Ok();
}

dds::DataWriterQos WriterQos(const proto::DdsQos& q, int max_instances) {
  dds::DataWriterQos qos = dds::DATAWRITER_QOS_DEFAULT;
  Apply(q, &qos);
  Limit(max_instances, q.depth(), &qos);
  // Synchronous: the sample is on the transport when write returns, so a
  // keep-last history never overwrites a sample that was not yet sent.
  qos.publish_mode().kind = dds::SYNCHRONOUS_PUBLISH_MODE;
  if (q.reliable()) {
    const int us =
        q.has_nack_suppression_us() ? q.nack_suppression_us() : kDefaultNackSuppressionUs;
    qos.reliable_writer_qos().times.nackSupressionDuration =
        eprosima::fastrtps::Duration_t(us / 1000000, static_cast<uint32_t>(us % 1000000) * 1000u);
  }
  return qos;
}

dds::DataReaderQos ReaderQos(const proto::DdsQos& q, int max_instances) {
  dds::DataReaderQos qos = dds::DATAREADER_QOS_DEFAULT;
  Apply(q, &qos);
  Limit(max_instances, q.depth(), &qos);
  return qos;
}

dds::DataReaderQos InputReaderQos(const proto::DdsQos& q, int max_instances) {
  dds::DataReaderQos qos = ReaderQos(q, max_instances);
  qos.endpoint().history_memory_policy = eprosima::fastrtps::rtps::PREALLOCATED_MEMORY_MODE;
  // Each payload is allocated at the full limit: start with one history's
  // worth and let the pool grow to what is in flight at once (the service
  // takes every sample as it arrives).
  auto& rl = qos.resource_limits();
  rl.allocated_samples = std::min(rl.max_samples, std::max(q.depth(), 1));
  return qos;
}

uint32_t MaxFilteredSampleBytes(const dds::DomainParticipantQos& qos) {
  // RTPS header, INFO_DST, INFO_TS and the DATA submessage's own header,
  // with room to spare.
  constexpr uint32_t kHeaders = 256;
  return FilteredFlowBytes(qos) - kHeaders;
}

void AddFilteredFlowController(dds::DomainParticipantQos* qos) {
  for (const auto& d : qos->flow_controllers()) {
    if (d->name != nullptr && std::string(d->name) == kFilteredFlowController) return;
  }
  auto d = std::make_shared<eprosima::fastdds::rtps::FlowControllerDescriptor>();
  d->name = kFilteredFlowController;
  d->max_bytes_per_period = static_cast<int32_t>(FilteredFlowBytes(*qos));
  d->period_ms = 1;
  qos->flow_controllers().push_back(d);
}

dds::DataWriterQos FilteredWriterQos(const proto::DdsQos& q, int max_instances) {
  dds::DataWriterQos qos = WriterQos(q, max_instances);
  qos.publish_mode().kind = dds::ASYNCHRONOUS_PUBLISH_MODE;
  qos.publish_mode().flow_controller_name = kFilteredFlowController;
  return qos;
}

}  // namespace pn4d::wire
