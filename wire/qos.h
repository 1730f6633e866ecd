// Turns pn4d's small QoS description (reliability, keep-last depth,
// durability) into Fast DDS reader and writer QoS, and holds the documented
// defaults of each endpoint. Pure functions, thread-safe.
#pragma once

#include <fastdds/dds/domain/qos/DomainParticipantQos.hpp>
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

// A reliable writer's nack suppression when its DdsQos leaves it unset:
// 5 ms (docs/topics.md, "Reliability timing"). Fast DDS's own 0 fires a
// timer on every write: the event thread wakes and takes the writer's
// mutex. 5000 fires it at most once per 5 ms per matched reader. A DdsQos
// that sets 0 gets Fast DDS's timing.
inline constexpr int kDefaultNackSuppressionUs = 5000;

// depth 1..10000, nack_suppression_us 0..1000000; `field` names the config
// field in the message.
Status ValidateQos(const proto::DdsQos& qos, const std::string& field);

// `max_instances` bounds the keyed instances (streams) an endpoint tracks;
// Fast DDS's own default is 10, far too few for a fleet.
eprosima::fastdds::dds::DataWriterQos WriterQos(const proto::DdsQos& qos, int max_instances);
eprosima::fastdds::dds::DataReaderQos ReaderQos(const proto::DdsQos& qos, int max_instances);
// A reader of robots' input (frames, PointCloud2): ReaderQos with payloads
// of a fixed size, the type's m_typeSize (service/sample_bounds.h,
// ReceptionLimit). Fast DDS then drops a larger sample as it arrives,
// before allocating for it; it reports that only in its log
// (wire::SetReceptionDropHandler), not as a lost sample. By default a reader grows
// a payload to any size a peer announces and keeps it: one huge sample, even
// one never completed, stays resident for good.
eprosima::fastdds::dds::DataReaderQos InputReaderQos(const proto::DdsQos& qos, int max_instances);

// Writers whose readers filter on the writer's side (the fleet's frames and
// states: wire/fleet_filter.h) send through a flow controller of this name.
// Fast DDS 2.9 sizes a sample's fragments to the largest message less fixed
// headers, without room for inline QoS, and writer-side filtering adds its
// ContentFilterInfo as inline QoS to every DATA_FRAG: a sample over 64 KB
// then never fits a UDP datagram. A best-effort writer drops it silently; a
// reliable one retries, and logs "Buffer too small", forever. A limited flow
// controller caps the fragment at its bytes per period, which this leaves
// kFilterInfoRoom below the transports' message size (docs/design/fleet.md).
inline constexpr char kFilteredFlowController[] = "pn4d_filtered";
inline constexpr uint32_t kFilterInfoRoom = 4096;
// Adds that controller to `qos`, with 1 ms periods (so at most about
// 60 MB/s through each writer that uses it), its bytes per period the
// smallest message size of `qos`'s transports less kFilterInfoRoom.
void AddFilteredFlowController(eprosima::fastdds::dds::DomainParticipantQos* qos);
// The largest serialised sample that a synchronous writer whose readers
// filter on its side can send over `qos`'s transports: one datagram, with
// room for the filter's inline QoS (samples over it would be fragmented,
// and those fragments never fit: above).
uint32_t MaxFilteredSampleBytes(const eprosima::fastdds::dds::DomainParticipantQos& qos);
// WriterQos, asynchronous through kFilteredFlowController: the participant
// must have it (ParticipantOptions::filtered_writers).
eprosima::fastdds::dds::DataWriterQos FilteredWriterQos(const proto::DdsQos& qos,
                                                        int max_instances);

}  // namespace pn4d::wire
