#include "wire/participant.h"

#include <fastdds/rtps/attributes/ServerAttributes.h>
#include <fastrtps/utils/IPLocator.h>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/domain/qos/DomainParticipantQos.hpp>
#include <fastdds/dds/log/Log.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>

#include <cstdlib>

#include "pn4d_batchPubSubTypes.h"
#include "pn4d_fleetPubSubTypes.h"
#include "pn4d_framesPubSubTypes.h"
#include "pn4d_labelsPubSubTypes.h"
#include "pn4d_telemetryPubSubTypes.h"
#include "sensor_msgs_pointcloud2PubSubTypes.h"
#include "wire/key_locked_type.h"
#include "wire/qos.h"

namespace pn4d::wire {
namespace dds = eprosima::fastdds::dds;

Status ParseInitialPeers(const std::string& peers, eprosima::fastrtps::rtps::LocatorList_t* out) {
  using eprosima::fastrtps::rtps::IPLocator;
  using eprosima::fastrtps::rtps::Locator_t;
  size_t start = 0;
  while (start <= peers.size()) {
    size_t end = peers.find(';', start);
    if (end == std::string::npos) end = peers.size();
    const std::string peer = peers.substr(start, end - start);
    start = end + 1;
    if (peer.empty()) continue;
    const size_t colon = peer.find(':');
    const std::string ip = peer.substr(0, colon);
    Locator_t locator;
    locator.kind = LOCATOR_KIND_UDPv4;
    int port = 0;
    if (colon != std::string::npos) {
      char* rest = nullptr;
      const long p = std::strtol(peer.c_str() + colon + 1, &rest, 10);
      if (rest == peer.c_str() + colon + 1 || *rest != '\0' || p < 1 || p > 65535) {
        return Status::InvalidArgument("initial peer '" + peer +
                                       "': expected IP or IP:PORT, PORT in 1..65535");
      }
      port = static_cast<int>(p);
    }
    if (!IPLocator::setIPv4(locator, ip) || !IPLocator::isIPv4(ip)) {
      return Status::InvalidArgument("initial peer '" + peer + "': '" + ip +
                                     "' is not an IPv4 address (expected IP[:PORT][;...])");
    }
    locator.port = static_cast<uint32_t>(port);
    out->push_back(locator);
  }
  if (out->empty()) {
    return Status::InvalidArgument("initial peers '" + peers + "': expected IP[:PORT][;...]");
  }
  return Status::Ok();
}

Status CreateParticipant(const ParticipantOptions& opt, dds::DomainParticipant** out) {
  if (opt.domain_id < 0 || opt.domain_id > 232) {
    return Status::InvalidArgument("DDS domain id " + std::to_string(opt.domain_id) +
                                   ", expected 0..232");
  }
  auto* factory = dds::DomainParticipantFactory::get_instance();
  dds::DomainParticipantQos qos = dds::PARTICIPANT_QOS_DEFAULT;
  if (!opt.profiles_file.empty()) {
    if (factory->load_XML_profiles_file(opt.profiles_file) != ReturnCode_t::RETCODE_OK) {
      return Status::InvalidArgument("DDS profiles file " + opt.profiles_file +
                                     ": cannot be read or is not valid Fast DDS XML");
    }
    if (opt.profile.empty()) {
      return Status::InvalidArgument("DDS profiles file " + opt.profiles_file +
                                     " given without a participant profile name");
    }
    if (factory->get_participant_qos_from_profile(opt.profile, qos) != ReturnCode_t::RETCODE_OK) {
      return Status::NotFound("DDS participant profile '" + opt.profile + "' is not in " +
                              opt.profiles_file);
    }
  }
  if (!opt.name.empty()) qos.name(opt.name);
  if (!opt.security.enabled() && !opt.security.identity.empty()) {
    return Status::InvalidArgument("identity '" + opt.security.identity +
                                   "' given without a security directory (--security DIR)");
  }
  if (opt.security.enabled()) {
    PN4D_RETURN_IF_ERROR(ApplySecurity(opt.security, &qos));
    InstallFastDdsLog();
  }
  if (!opt.discovery_servers.empty()) {
    auto& discovery = qos.wire_protocol().builtin.discovery_config;
    discovery.m_DiscoveryServers.clear();
    if (!eprosima::fastdds::rtps::load_environment_server_info(opt.discovery_servers,
                                                               discovery.m_DiscoveryServers) ||
        discovery.m_DiscoveryServers.empty()) {
      return Status::InvalidArgument("discovery servers '" + opt.discovery_servers +
                                     "': expected IP:PORT[;IP:PORT...]");
    }
    discovery.discoveryProtocol = eprosima::fastrtps::rtps::DiscoveryProtocol_t::CLIENT;
  }
  if (!opt.initial_peers.empty()) {
    eprosima::fastrtps::rtps::LocatorList_t peers;
    if (Status st = ParseInitialPeers(opt.initial_peers, &peers); !st.ok()) return st;
    for (const auto& l : peers) qos.wire_protocol().builtin.initialPeersList.push_back(l);
  }
  if (opt.lease_ms > 0) {
    auto& discovery = qos.wire_protocol().builtin.discovery_config;
    discovery.leaseDuration = eprosima::fastrtps::Duration_t(opt.lease_ms * 1e-3);
    discovery.leaseDuration_announcementperiod =
        eprosima::fastrtps::Duration_t(opt.lease_ms * 1e-3 / 3);
  }
  if (opt.filtered_writers) AddFilteredFlowController(&qos);
  dds::DomainParticipant* p =
      opt.security.enabled()
          ? factory->create_participant(opt.domain_id, qos, SecurityDiscoveryListener(),
                                        dds::StatusMask::none())
          : factory->create_participant(opt.domain_id, qos);
  if (p == nullptr) {
    if (opt.security.enabled()) {
      // Fast DDS logs from its own thread: let the reason out before the caller exits.
      dds::Log::Flush();
      return Status::IoError("cannot create a secure DDS participant as '" + opt.security.identity +
                             "' from " + opt.security.dir + " on domain " +
                             std::to_string(opt.domain_id) +
                             " (the pn4d security line above says why)");
    }
    return Status::IoError("cannot create a DDS participant on domain " +
                           std::to_string(opt.domain_id) + " (see Fast DDS log above)");
  }
  *out = p;
  return Status::Ok();
}

Status CreateDiscoveryServer(int domain_id, int id, const std::string& listen,
                             dds::DomainParticipant** out) {
  const size_t colon = listen.rfind(':');
  int port = 0;
  if (colon != std::string::npos) port = std::atoi(listen.c_str() + colon + 1);
  if (colon == std::string::npos || colon == 0 || port <= 0 || port > 65535) {
    return Status::InvalidArgument("--listen '" + listen + "': expected IP:PORT");
  }
  eprosima::fastrtps::rtps::GuidPrefix_t prefix;
  if (id < 0 || !eprosima::fastdds::rtps::get_server_client_default_guidPrefix(id, prefix)) {
    return Status::InvalidArgument("--id " + std::to_string(id) + ": expected 0..255");
  }
  eprosima::fastrtps::rtps::Locator_t locator;
  eprosima::fastrtps::rtps::IPLocator::setIPv4(locator, listen.substr(0, colon));
  locator.port = static_cast<uint32_t>(port);
  dds::DomainParticipantQos qos = dds::PARTICIPANT_QOS_DEFAULT;
  qos.name("pn4d-discovery-" + std::to_string(id));
  qos.wire_protocol().prefix = prefix;
  auto& builtin = qos.wire_protocol().builtin;
  builtin.discovery_config.discoveryProtocol =
      eprosima::fastrtps::rtps::DiscoveryProtocol_t::SERVER;
  builtin.metatrafficUnicastLocatorList.push_back(locator);
  dds::DomainParticipant* p =
      dds::DomainParticipantFactory::get_instance()->create_participant(domain_id, qos);
  if (p == nullptr) {
    return Status::IoError("cannot start a discovery server on " + listen +
                           " (see Fast DDS log above)");
  }
  *out = p;
  return Status::Ok();
}

Status RegisterTypes(dds::DomainParticipant* participant, const ServiceNames& names) {
  auto reg = [&](dds::TopicDataType* t, const std::string& name, bool keyed = false) {
    // A type support registered under the name before (the service's
    // bounded input types) is kept.
    if (!participant->find_type(name).empty()) {
      delete t;
      return true;
    }
    if (!keyed) t->m_isGetKeyDefined = false;
    return dds::TypeSupport(t).register_type(participant, name) == ReturnCode_t::RETCODE_OK;
  };
  if (!reg(new KeyLockedType<msg::PointFramePubSubType>(), names.frames.type, names.frames.keyed) ||
      !reg(new KeyLockedType<msg::FrameLabelsPubSubType>(), names.labels.type,
           names.labels.keyed) ||
      !reg(new msg::TelemetryPubSubType(), names.telemetry.type) ||
      !reg(new msg::BatchRequestPubSubType(), names.batch_request.type) ||
      !reg(new msg::BatchReplyPubSubType(), names.batch_reply.type) ||
      !reg(new KeyLockedType<msg::ReplicaAnnouncePubSubType>(), names.replicas.type, true) ||
      !reg(new KeyLockedType<msg::StreamStatePubSubType>(), names.stream_state.type, true) ||
      !reg(new sensor_msgs::msg::dds_::PointCloud2_PubSubType(), kPointCloud2TypeName)) {
    return Status::IoError("cannot register the pn4d DDS types");
  }
  return Status::Ok();
}

void DeleteParticipant(dds::DomainParticipant* participant) {
  if (participant == nullptr) return;
  participant->delete_contained_entities();
  dds::DomainParticipantFactory::get_instance()->delete_participant(participant);
}

}  // namespace pn4d::wire
