// Turns pn4d's small QoS description (reliability, keep-last depth,
// durability) into Fast DDS reader and writer QoS, and holds the documented
// defaults of each endpoint. Pure functions, thread-safe.
#pragma once

#include <fastdds/dds/publisher/qos/DataWriterQos.hpp>
#include <fastdds/dds/subscriber/qos/DataReaderQos.hpp>

#include "common/status.h"
#include "pn4d/proto/wire_config.pb.h"

namespace pn4d::wire {

// ROS 2 sensor-data QoS: best effort, keep last 5, volatile.
proto::DdsQos DefaultInputQos();
// Labels: reliable, keep last 32 per stream.
proto::DdsQos DefaultLabelsQos();
// Telemetry: reliable, transient local, keep last 1.
proto::DdsQos DefaultTelemetryQos();
// Batch request and reply: reliable, keep last 8.
proto::DdsQos DefaultBatchQos();

// depth >= 1; `field` names the config field in the message.
Status ValidateQos(const proto::DdsQos& qos, const std::string& field);

// `max_instances` bounds the keyed instances (streams) an endpoint tracks;
// Fast DDS's own default is 10, far too few for a fleet.
eprosima::fastdds::dds::DataWriterQos WriterQos(const proto::DdsQos& qos, int max_instances);
eprosima::fastdds::dds::DataReaderQos ReaderQos(const proto::DdsQos& qos, int max_instances);

}  // namespace pn4d::wire
