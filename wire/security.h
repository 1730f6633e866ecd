// DDS Security for pn4d participants (docs/design/security.md): Fast DDS
// 2.9's built-in plugins (PKI-DH authentication, Access-Permissions, AES-GCM-
// GMAC) configured from a directory made by scripts/pki.sh and one identity
// name in it. No cryptography here: these functions only point Fast DDS at
// the files, after checking that they are there.
//
// Thread-safety: the functions are safe to call from any thread;
// InstallFastDdsLog's consumer runs on Fast DDS's logging thread.
#pragma once

#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <fastdds/dds/domain/qos/DomainParticipantQos.hpp>
#include <functional>
#include <string>
#include <vector>

#include "common/status.h"

namespace pn4d::wire {

struct SecurityOptions {
  std::string dir;       // scripts/pki.sh output; empty: security off
  std::string identity;  // DIR/identities/<identity>/
  bool enabled() const { return !dir.empty(); }
};

// The identity names DIR holds (sorted), for error messages and --help.
std::vector<std::string> SecurityIdentities(const std::string& dir);

// Checks DIR's layout for `identity` (trust anchors, governance, the
// identity's certificate, key and permissions) and adds the plugins'
// properties to `qos`. Every missing piece is named with its path.
Status ApplySecurity(const SecurityOptions& opt, eprosima::fastdds::dds::DomainParticipantQos* qos);

// Makes Fast DDS's security errors visible and clear: each becomes one line,
// "pn4d security: <what was refused and why> [Fast DDS: ...]", given to the
// sink (SetSecurityLogSink; stderr without one). Other Fast DDS errors and
// warnings are passed on as Fast DDS words them. Idempotent; called by
// CreateParticipant for secure participants, and by pn4d-serve's DdsService
// for every participant (its reception drops, below).
void InstallFastDdsLog();

// A reader with fixed-size payloads (wire::InputReaderQos) drops a larger
// sample as it arrives and says so only in Fast DDS's log, without naming
// the reader. Once InstallFastDdsLog has run, each such drop calls
// `handler(sample_bytes, payload_bytes)` on Fast DDS's logging thread,
// instead of passing the line on. Empty: the line is passed on. One handler
// per process (the last one set).
void SetReceptionDropHandler(std::function<void(uint64_t bytes, uint64_t limit)> handler);

// Where the lines of InstallFastDdsLog go: `sink(is_error, line)`, called
// on Fast DDS's logging thread (pn4d-serve hands them to its spdlog log).
// Empty: stderr. Call before the first secure participant is created.
void SetSecurityLogSink(std::function<void(bool is_error, const std::string& line)> sink);

// The participant listener CreateParticipant gives a secure participant:
// it notes each discovered endpoint's topic, whether it is this process's
// or a peer's, and each peer's certificate subject (its identity token), so
// that a refusal line, in which Fast DDS names one endpoint by GUID only,
// names the topic, the direction and the peer. It overrides no status
// callback. Lives as long as the process.
eprosima::fastdds::dds::DomainParticipantListener* SecurityDiscoveryListener();

// The plain-words reason for a Fast DDS security log message, or "" when
// the message is not one of the refusals pn4d knows (it is then printed as
// it is). Exposed for its unit test.
std::string SecurityRefusalReason(const std::string& fastdds_message);

}  // namespace pn4d::wire
