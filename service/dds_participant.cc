#include "service/dds_participant.h"

#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/domain/qos/DomainParticipantQos.hpp>

namespace pn4d::service {
namespace dds = eprosima::fastdds::dds;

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
  dds::DomainParticipant* p = factory->create_participant(opt.domain_id, qos);
  if (p == nullptr) {
    return Status::IoError("cannot create a DDS participant on domain " +
                           std::to_string(opt.domain_id) + " (see Fast DDS log above)");
  }
  *out = p;
  return Status::Ok();
}

void DeleteParticipant(dds::DomainParticipant* participant) {
  if (participant == nullptr) return;
  participant->delete_contained_entities();
  dds::DomainParticipantFactory::get_instance()->delete_participant(participant);
}

}  // namespace pn4d::service
