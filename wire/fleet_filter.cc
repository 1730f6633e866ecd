#include "wire/fleet_filter.h"

#include <fastdds/dds/topic/IContentFilter.hpp>
#include <fastdds/dds/topic/IContentFilterFactory.hpp>

#include <cstdlib>
#include <cstring>

#include "common/rendezvous.h"

namespace pn4d::wire {
namespace dds = eprosima::fastdds::dds;
using eprosima::fastrtps::types::ReturnCode_t;

namespace {

class FleetRankFilter final : public dds::IContentFilter {
 public:
  FleetRankFilter(std::string self, int replication, std::vector<std::string> members,
                  std::vector<std::vector<std::string>> before)
      : self_(std::move(self)),
        replication_(replication),
        members_(std::move(members)),
        before_(std::move(before)) {}

  bool evaluate(const SerializedPayload& payload, const FilterSampleInfo&,
                const GUID_t&) const override {
    std::string_view stream;
    if (!LeadingCdrString(payload, &stream)) return true;  // the reader's validator says why
    if (Passes(stream, members_)) return true;
    for (const auto& set : before_) {
      if (!set.empty() && Passes(stream, set)) return true;
    }
    return false;
  }

  const std::string& self() const { return self_; }

 private:
  bool Passes(std::string_view stream, const std::vector<std::string>& set) const {
    const int rank = AssignmentRank(stream, self_, set);
    return rank >= 0 && rank < replication_;
  }

  std::string self_;
  int replication_;
  std::vector<std::string> members_;
  std::vector<std::vector<std::string>> before_;  // the sets before, in grace
};

class AddresseeFilter final : public dds::IContentFilter {
 public:
  explicit AddresseeFilter(std::string self) : self_(std::move(self)) {}
  bool evaluate(const SerializedPayload& payload, const FilterSampleInfo&,
                const GUID_t&) const override {
    std::string_view to;
    if (!LeadingCdrStringAt(payload, 2, &to)) return false;
    if (to.size() == 2 && to[0] == kEveryReplica[0] && to[1] == kNoticeMark) return true;
    if (to.size() == self_.size() + 1 && to.back() == kNoticeMark) to.remove_suffix(1);
    return to == self_;
  }

 private:
  std::string self_;
};

class AddresseeFilterFactory : public dds::IContentFilterFactory {
 public:
  ReturnCode_t create_content_filter(const char*, const char*, const dds::TopicDataType*,
                                     const char* filter_expression, const ParameterSeq&,
                                     dds::IContentFilter*& filter_instance) override {
    if (filter_expression == nullptr) return ReturnCode_t::RETCODE_OK;  // no parameters to update
    if (*filter_expression == '\0') return ReturnCode_t::RETCODE_BAD_PARAMETER;
    delete static_cast<AddresseeFilter*>(filter_instance);
    filter_instance = new AddresseeFilter(filter_expression);
    return ReturnCode_t::RETCODE_OK;
  }
  ReturnCode_t delete_content_filter(const char*, dds::IContentFilter* filter_instance) override {
    delete static_cast<AddresseeFilter*>(filter_instance);
    return ReturnCode_t::RETCODE_OK;
  }
};

class FleetRankFilterFactory : public dds::IContentFilterFactory {
 public:
  ReturnCode_t create_content_filter(const char*, const char*, const dds::TopicDataType*,
                                     const char* filter_expression,
                                     const ParameterSeq& filter_parameters,
                                     dds::IContentFilter*& filter_instance) override {
    // An update of the parameters alone passes no expression: keep the id.
    std::string self;
    if (filter_expression != nullptr) {
      self = filter_expression;
    } else if (filter_instance != nullptr) {
      self = static_cast<FleetRankFilter*>(filter_instance)->self();
    }
    if (self.empty() || filter_parameters.length() < 1) return ReturnCode_t::RETCODE_BAD_PARAMETER;
    char* end = nullptr;
    const long replication = std::strtol(filter_parameters[0], &end, 10);
    if (end == filter_parameters[0] || *end != '\0' || replication < 1) {
      return ReturnCode_t::RETCODE_BAD_PARAMETER;
    }
    std::vector<std::string> members;
    std::vector<std::vector<std::string>> before;
    std::vector<std::string>* into = &members;
    for (ParameterSeq::size_type i = 1; i < filter_parameters.length(); ++i) {
      if (std::strcmp(filter_parameters[i], "|") == 0) {
        into = &before.emplace_back();
      } else {
        into->emplace_back(filter_parameters[i]);
      }
    }
    // Only this factory makes the filters it is given back.
    delete static_cast<FleetRankFilter*>(filter_instance);
    filter_instance = new FleetRankFilter(self, static_cast<int>(replication), std::move(members),
                                          std::move(before));
    return ReturnCode_t::RETCODE_OK;
  }

  ReturnCode_t delete_content_filter(const char*, dds::IContentFilter* filter_instance) override {
    delete static_cast<FleetRankFilter*>(filter_instance);
    return ReturnCode_t::RETCODE_OK;
  }
};

}  // namespace

Status RegisterFleetFilter(dds::DomainParticipant* participant) {
  // They outlive every participant: Fast DDS keeps the pointers.
  static FleetRankFilterFactory rank_factory;
  static AddresseeFilterFactory addressee_factory;
  const std::pair<const char*, dds::IContentFilterFactory*> classes[] = {
      {kFleetFilterClass, &rank_factory}, {kAddresseeFilterClass, &addressee_factory}};
  for (const auto& [name, factory] : classes) {
    if (participant->lookup_content_filter_factory(name) != nullptr) continue;
    if (participant->register_content_filter_factory(name, factory) != ReturnCode_t::RETCODE_OK) {
      return Status::IoError(std::string("cannot register the DDS content filter class ") + name);
    }
  }
  return Status::Ok();
}

std::vector<std::string> FleetFilterParameters(int replication,
                                               const std::vector<std::string>& members,
                                               const std::vector<std::string>& previous,
                                               const std::vector<std::string>& earlier) {
  std::vector<std::string> p = {std::to_string(replication)};
  p.insert(p.end(), members.begin(), members.end());
  if (!previous.empty() || !earlier.empty()) {
    p.push_back("|");
    p.insert(p.end(), previous.begin(), previous.end());
  }
  if (!earlier.empty()) {
    p.push_back("|");
    p.insert(p.end(), earlier.begin(), earlier.end());
  }
  return p;
}

bool LeadingCdrString(const eprosima::fastrtps::rtps::SerializedPayload_t& payload,
                      std::string_view* out) {
  return LeadingCdrStringAt(payload, 0, out);
}

bool LeadingCdrStringAt(const eprosima::fastrtps::rtps::SerializedPayload_t& payload, int index,
                        std::string_view* out) {
  // 4 bytes of encapsulation header, then the strings: each a uint32 length
  // (aligned to 4 from the start of the body) that counts the terminating
  // NUL, then its bytes.
  constexpr uint32_t kHeader = 4;
  if (payload.data == nullptr || payload.length < kHeader) return false;
  const bool little_endian = payload.data[1] & 1;
  const uint32_t body = payload.length - kHeader;
  const unsigned char* base = payload.data + kHeader;
  uint32_t at = 0;
  for (int i = 0;; ++i) {
    at = (at + 3) & ~3u;
    if (at > body || body - at < 4) return false;
    uint32_t length = 0;
    for (int b = 0; b < 4; ++b) {
      length |= static_cast<uint32_t>(base[at + (little_endian ? b : 3 - b)]) << (8 * b);
    }
    at += 4;
    if (length == 0 || length > body - at) return false;
    if (i == index) {
      *out = std::string_view(reinterpret_cast<const char*>(base + at), length - 1);
      return true;
    }
    at += length;
  }
}

}  // namespace pn4d::wire
