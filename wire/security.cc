#include "wire/security.h"

#include <openssl/err.h>
#include <openssl/pem.h>
#include <openssl/pkcs7.h>
#include <openssl/x509.h>
#include <openssl/x509_vfy.h>
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <fastdds/dds/log/Log.hpp>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <sstream>

namespace pn4d::wire {
namespace dds = eprosima::fastdds::dds;
namespace fs = std::filesystem;

namespace {

std::string FileUri(const fs::path& p) { return "file://" + fs::absolute(p).string(); }

std::string OpenSslError() {
  const unsigned long e = ERR_get_error();
  ERR_clear_error();
  const char* reason = e == 0 ? nullptr : ERR_reason_error_string(e);
  return reason != nullptr ? reason : "unknown OpenSSL error";
}

std::unique_ptr<X509, decltype(&X509_free)> ReadCert(const fs::path& p) {
  std::unique_ptr<X509, decltype(&X509_free)> cert(nullptr, X509_free);
  if (BIO* bio = BIO_new_file(p.c_str(), "r")) {
    cert.reset(PEM_read_bio_X509(bio, nullptr, nullptr, nullptr));
    BIO_free(bio);
  }
  return cert;
}

using Store = std::unique_ptr<X509_STORE, decltype(&X509_STORE_free)>;

Status TrustAnchor(const fs::path& ca_file, Store* store) {
  auto ca = ReadCert(ca_file);
  if (!ca) return Status::InvalidArgument(ca_file.string() + ": not a PEM certificate");
  store->reset(X509_STORE_new());
  X509_STORE_add_cert(store->get(), ca.get());
  return Status::Ok();
}

// The checks Fast DDS makes of a participant's own files at start-up, made
// first so that a refusal names the file and the reason (Fast DDS 2.9
// only says that the participant could not be created). Verification only,
// by OpenSSL: the same library Fast DDS uses.
Status CheckOwnCredentials(const fs::path& identity_ca, const fs::path& cert_file,
                           const fs::path& permissions_ca, const fs::path& governance,
                           const fs::path& permissions) {
  Store ids(nullptr, X509_STORE_free);
  PN4D_RETURN_IF_ERROR(TrustAnchor(identity_ca, &ids));
  auto cert = ReadCert(cert_file);
  if (!cert) return Status::InvalidArgument(cert_file.string() + ": not a PEM certificate");
  std::unique_ptr<X509_STORE_CTX, decltype(&X509_STORE_CTX_free)> ctx(X509_STORE_CTX_new(),
                                                                      X509_STORE_CTX_free);
  X509_STORE_CTX_init(ctx.get(), ids.get(), cert.get(), nullptr);
  if (X509_verify_cert(ctx.get()) != 1) {
    const int err = X509_STORE_CTX_get_error(ctx.get());
    return Status::InvalidArgument("identity certificate " + cert_file.string() +
                                   " does not verify against " + identity_ca.string() + ": " +
                                   X509_verify_cert_error_string(err));
  }
  Store perms(nullptr, X509_STORE_free);
  PN4D_RETURN_IF_ERROR(TrustAnchor(permissions_ca, &perms));
  for (const fs::path& doc : {governance, permissions}) {
    BIO* in = BIO_new_file(doc.c_str(), "r");
    BIO* content = nullptr;
    PKCS7* p7 = in == nullptr ? nullptr : SMIME_read_PKCS7(in, &content);
    const bool ok =
        p7 != nullptr && PKCS7_verify(p7, nullptr, perms.get(), content, nullptr, PKCS7_TEXT) == 1;
    const std::string why = ok ? "" : OpenSslError();
    PKCS7_free(p7);
    BIO_free(content);
    BIO_free(in);
    if (!ok) {
      return Status::InvalidArgument("signed document " + doc.string() +
                                     " does not verify against " + permissions_ca.string() + ": " +
                                     why + " (edited after signing, or signed by another CA; " +
                                     "scripts/pki.sh re-signs it)");
    }
  }
  return Status::Ok();
}

// Endpoints and participants as discovery reported them. Fast DDS's line
// for a refused match names one endpoint by GUID only, and which one it is
// (this process's or the peer's) changes what was refused.
class DiscoveredEndpoints {
 public:
  struct Endpoint {
    bool local = false;  // this process's own
    bool writer = false;
    std::string topic;
    std::string participant;  // GUID prefix, as Fast DDS prints it
    uint64_t order = 0;       // discovery order
  };

  static DiscoveredEndpoints& Get() {
    static DiscoveredEndpoints* r = new DiscoveredEndpoints();
    return *r;
  }
  void Note(const eprosima::fastrtps::rtps::GUID_t& guid, Endpoint e) {
    std::ostringstream key, prefix;
    key << guid;
    prefix << guid.guidPrefix;
    e.participant = prefix.str();
    std::lock_guard lock(mu_);
    if (by_guid_.size() >= kMaxEntries) by_guid_.clear();  // bounded; only names are lost
    e.order = ++order_;
    by_guid_[key.str()] = std::move(e);
  }
  void NoteParticipant(const eprosima::fastrtps::rtps::GuidPrefix_t& prefix,
                       const std::string& subject) {
    std::ostringstream key;
    key << prefix;
    std::lock_guard lock(mu_);
    if (subjects_.size() >= kMaxEntries) subjects_.clear();
    subjects_[key.str()] = subject;
  }
  // The endpoint whose GUID is `guid` (as Fast DDS prints it), if known.
  bool Find(const std::string& guid, Endpoint* out) {
    std::lock_guard lock(mu_);
    auto it = by_guid_.find(guid);
    if (it == by_guid_.end()) return false;
    *out = it->second;
    return true;
  }
  // "/CN=robot-1 (participant 01.0f...)" for a participant's GUID prefix.
  std::string Peer(const std::string& participant) {
    std::lock_guard lock(mu_);
    auto it = subjects_.find(participant);
    return (it == subjects_.end() ? std::string("a participant") : it->second) + " (participant " +
           participant + ")";
  }
  // The peer of the remote endpoint of that kind discovered last on `topic`.
  std::string LatestPeerOn(const std::string& topic, bool writer) {
    std::string participant;
    {
      std::lock_guard lock(mu_);
      uint64_t latest = 0;
      for (const auto& [guid, e] : by_guid_) {
        if (!e.local && e.writer == writer && e.topic == topic && e.order > latest) {
          latest = e.order;
          participant = e.participant;
        }
      }
    }
    return participant.empty() ? "" : Peer(participant);
  }

 private:
  static constexpr size_t kMaxEntries = 4096;
  std::mutex mu_;
  uint64_t order_ = 0;
  std::map<std::string, Endpoint> by_guid_;
  std::map<std::string, std::string> subjects_;  // GUID prefix -> certificate subject
};

class DiscoveryNotes : public dds::DomainParticipantListener {
 public:
  void on_participant_discovery(
      dds::DomainParticipant*, eprosima::fastrtps::rtps::ParticipantDiscoveryInfo&& info) override {
    using eprosima::fastrtps::rtps::DataHolderHelper;
    if (const std::string* subject =
            DataHolderHelper::find_property_value(info.info.identity_token_, "dds.cert.sn")) {
      DiscoveredEndpoints::Get().NoteParticipant(info.info.m_guid.guidPrefix, *subject);
    }
  }
  void on_publisher_discovery(dds::DomainParticipant* p,
                              eprosima::fastrtps::rtps::WriterDiscoveryInfo&& info) override {
    DiscoveredEndpoints::Endpoint e;
    e.local = p != nullptr && info.info.guid().guidPrefix == p->guid().guidPrefix;
    e.writer = true;
    e.topic = info.info.topicName().c_str();
    DiscoveredEndpoints::Get().Note(info.info.guid(), std::move(e));
  }
  void on_subscriber_discovery(dds::DomainParticipant* p,
                               eprosima::fastrtps::rtps::ReaderDiscoveryInfo&& info) override {
    DiscoveredEndpoints::Endpoint e;
    e.local = p != nullptr && info.info.guid().guidPrefix == p->guid().guidPrefix;
    e.writer = false;
    e.topic = info.info.topicName().c_str();
    DiscoveredEndpoints::Get().Note(info.info.guid(), std::move(e));
  }
};

// Fast DDS 2.9 logs "Security manager returns an error for reader G" when
// the security manager refuses to pair a discovered remote writer with
// local reader G (the two sides' endpoint security attributes differ, or
// the peer's permissions do not grant the topic), and "... for writer G"
// for a remote reader refused by local writer G; for its built-in
// endpoints G is the remote one. `rest` is the text after "for ".
std::string EndpointRefusalReason(const std::string& rest) {
  std::istringstream words(rest);
  std::string kind, guid;
  words >> kind >> guid;
  const bool writer = kind == "writer";
  DiscoveredEndpoints::Endpoint e;
  if (!DiscoveredEndpoints::Get().Find(guid, &e)) {
    return "refused to match a " + kind + " (" + guid +
           ") with a peer's endpoint: their security attributes (governance) or the peer's "
           "permissions do not match";
  }
  if (!e.local) {
    return "refused the " + std::string(writer ? "writer" : "reader") + " on " + e.topic + " of " +
           DiscoveredEndpoints::Get().Peer(e.participant) +
           ": its security attributes (governance) or permissions do not match this side's";
  }
  // This process's endpoint refused the peer's of the other kind.
  // Fast DDS does not say which peer's endpoint it refused: the one
  // discovered last on the topic is named, as the likely one.
  const std::string peer = DiscoveredEndpoints::Get().LatestPeerOn(e.topic, !writer);
  const std::string kind_there = writer ? "reader" : "writer";
  const std::string who =
      peer.empty() ? "" : "; the latest " + kind_there + " discovered on it: " + peer;
  if (writer) {
    return "refused a remote reader on " + e.topic +
           ": the peer may not subscribe to this topic (its permissions do not grant it, or its "
           "governance does not protect the topic as this side's does)" +
           who;
  }
  return "refused a remote writer on " + e.topic +
         ": the peer may not publish on this topic (its permissions do not grant it, or its "
         "governance does not protect the topic as this side's does: a DDS stack that skipped "
         "its own access-control check)" +
         who;
}

std::mutex& SinkMutex() {
  static std::mutex* mu = new std::mutex();
  return *mu;
}
std::function<void(bool, const std::string&)>& Sink() {
  static auto* sink = new std::function<void(bool, const std::string&)>();
  return *sink;
}

void Emit(bool is_error, const std::string& line) {
  std::lock_guard lock(SinkMutex());
  if (Sink()) {
    Sink()(is_error, line);
    return;
  }
  std::fprintf(stderr, "%s\n", line.c_str());
  std::fflush(stderr);
}

std::function<void(uint64_t, uint64_t)>& DropHandler() {
  static auto* handler = new std::function<void(uint64_t, uint64_t)>();
  return *handler;
}

// Fast DDS 2.9's words (ReaderHistory::can_change_be_added_nts): "Change
// payload size of 'N' bytes is larger than the history payload size of 'M'
// bytes and cannot be resized."
bool ParseReceptionDrop(const std::string& m, uint64_t* bytes, uint64_t* limit) {
  static const char kHead[] = "Change payload size of '";
  static const char kMiddle[] = "' bytes is larger than the history payload size of '";
  const size_t a = m.find(kHead);
  if (a == std::string::npos) return false;
  const size_t b = m.find(kMiddle, a);
  if (b == std::string::npos) return false;
  try {
    *bytes = std::stoull(m.substr(a + sizeof(kHead) - 1));
    *limit = std::stoull(m.substr(b + sizeof(kMiddle) - 1));
  } catch (const std::exception&) {
    return false;
  }
  return true;
}

class SecurityLogConsumer : public dds::LogConsumer {
 public:
  void Consume(const dds::Log::Entry& e) override {
    const std::string category = e.context.category != nullptr ? e.context.category : "";
    if (e.kind == dds::Log::Kind::Error && category == "RTPS_READER_HISTORY") {
      uint64_t bytes = 0;
      uint64_t limit = 0;
      std::lock_guard lock(SinkMutex());
      if (DropHandler() && ParseReceptionDrop(e.message, &bytes, &limit)) {
        DropHandler()(bytes, limit);
        return;
      }
    }
    const bool security = category.find("SECURITY") != std::string::npos;
    // Warnings are shown for security only (Fast DDS's default shows none),
    // and not the one every secure match logs while keys are exchanged.
    if (e.kind != dds::Log::Kind::Error &&
        (!security || e.message.find("No key material yet") != std::string::npos)) {
      return;
    }
    const bool is_error = e.kind == dds::Log::Kind::Error;
    const char* kind = is_error ? "error" : "warning";
    std::string reason = SecurityRefusalReason(e.message);
    // A refused remote endpoint, named by its GUID: its topic and its peer.
    static const char* kRemoteChecks[] = {"Error checking create remote writer ",
                                          "Error checking create remote reader "};
    for (const char* check : kRemoteChecks) {
      const size_t at = e.message.find(check);
      if (reason.empty() || at == std::string::npos) continue;
      std::istringstream words(e.message.substr(at + std::strlen(check)));
      std::string guid;
      words >> guid;
      DiscoveredEndpoints::Endpoint ep;
      if (DiscoveredEndpoints::Get().Find(guid, &ep)) {
        reason += " (the " + std::string(ep.writer ? "writer" : "reader") + " on " + ep.topic +
                  " of " + DiscoveredEndpoints::Get().Peer(ep.participant) + ")";
      }
    }
    char line[4096];
    if (!reason.empty()) {
      std::snprintf(line, sizeof(line), "pn4d security: %s [Fast DDS %s %s: %s]", reason.c_str(),
                    category.c_str(), kind, e.message.c_str());
    } else if (security) {
      std::snprintf(line, sizeof(line), "pn4d security: Fast DDS %s %s: %s", category.c_str(), kind,
                    e.message.c_str());
    } else {
      std::snprintf(line, sizeof(line), "Fast DDS %s %s: %s", category.c_str(), kind,
                    e.message.c_str());
    }
    Emit(is_error, line);
  }
};

}  // namespace

std::vector<std::string> SecurityIdentities(const std::string& dir) {
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(fs::path(dir) / "identities", ec)) {
    if (entry.is_directory()) names.push_back(entry.path().filename().string());
  }
  std::sort(names.begin(), names.end());
  return names;
}

Status ApplySecurity(const SecurityOptions& opt, dds::DomainParticipantQos* qos) {
  const fs::path dir(opt.dir);
  if (!fs::is_directory(dir)) {
    return Status::InvalidArgument("security directory '" + opt.dir +
                                   "' does not exist (make one with scripts/pki.sh DIR)");
  }
  const std::vector<std::string> known = SecurityIdentities(opt.dir);
  std::string listed;
  for (const auto& n : known) listed += (listed.empty() ? "" : ", ") + n;
  if (opt.identity.empty()) {
    return Status::InvalidArgument("security directory '" + opt.dir +
                                   "' given without an identity; expected one of: " + listed);
  }
  const fs::path id = dir / "identities" / opt.identity;
  if (!fs::is_directory(id)) {
    return Status::NotFound(
        "identity '" + opt.identity + "' is not in " + (dir / "identities").string() +
        "; expected one of: " + (listed.empty() ? "(none)" : listed) +
        " (add it with scripts/pki.sh " + opt.dir + " " + opt.identity + ":ROLE)");
  }
  const struct {
    const char* property;
    fs::path file;
  } files[] = {
      {"dds.sec.auth.builtin.PKI-DH.identity_ca", dir / "identity_ca.cert.pem"},
      {"dds.sec.auth.builtin.PKI-DH.identity_certificate", id / "cert.pem"},
      {"dds.sec.auth.builtin.PKI-DH.private_key", id / "key.pem"},
      {"dds.sec.access.builtin.Access-Permissions.permissions_ca", dir / "permissions_ca.cert.pem"},
      {"dds.sec.access.builtin.Access-Permissions.governance", dir / "governance.p7s"},
      {"dds.sec.access.builtin.Access-Permissions.permissions", id / "permissions.p7s"},
  };
  for (const auto& f : files) {
    if (!fs::is_regular_file(f.file)) {
      return Status::NotFound("security file " + f.file.string() + " is missing (for " +
                              f.property + "; scripts/pki.sh " + opt.dir + " makes it)");
    }
  }
  if (Status st = CheckOwnCredentials(files[0].file, files[1].file, files[3].file, files[4].file,
                                      files[5].file);
      !st.ok()) {
    return Status::InvalidArgument("identity '" + opt.identity + "': " + st.message());
  }
  auto& props = qos->properties().properties();
  props.emplace_back("dds.sec.auth.plugin", "builtin.PKI-DH");
  props.emplace_back("dds.sec.access.plugin", "builtin.Access-Permissions");
  props.emplace_back("dds.sec.crypto.plugin", "builtin.AES-GCM-GMAC");
  for (const auto& f : files) props.emplace_back(f.property, FileUri(f.file));
  return Status::Ok();
}

dds::DomainParticipantListener* SecurityDiscoveryListener() {
  static DiscoveryNotes* listener = new DiscoveryNotes();
  return listener;
}

void SetSecurityLogSink(std::function<void(bool is_error, const std::string& line)> sink) {
  std::lock_guard lock(SinkMutex());
  Sink() = std::move(sink);
}

void SetReceptionDropHandler(std::function<void(uint64_t bytes, uint64_t limit)> handler) {
  std::lock_guard lock(SinkMutex());
  DropHandler() = std::move(handler);
}

void InstallFastDdsLog() {
  static std::once_flag once;
  std::call_once(once, [] {
    dds::Log::ClearConsumers();
    dds::Log::RegisterConsumer(std::make_unique<SecurityLogConsumer>());
    dds::Log::SetVerbosity(dds::Log::Kind::Warning);
  });
}

std::string SecurityRefusalReason(const std::string& m) {
  // Fast DDS's texts (2.9) for the refusals pn4d's tests make, and the
  // words an operator needs. The peer is named by its GUID where Fast DDS
  // gives one; the matching Fast DDS text follows on the same line.
  static const struct {
    const char* fastdds;
    const char* reason;
  } kReasons[] = {
      {"unable to get local issuer certificate",
       "refused a participant: its identity certificate is not issued by this PKI's identity CA "
       "(a certificate from another CA, or this side holds another CA's identity_ca.cert.pem)"},
      {"self-signed certificate",
       "refused a participant: its identity certificate is not issued by this PKI's identity CA "
       "(self-signed)"},
      {"certificate has expired",
       "refused a participant: its identity certificate has expired (renew it: scripts/pki.sh; a "
       "local one stops this process from starting)"},
      {"certificate is not yet valid",
       "refused a participant: its identity certificate is not valid yet (a clock behind, or a "
       "certificate dated in the future)"},
      {"PermissionsCA differs from local",
       "refused a participant: its permissions document is signed by another permissions CA "
       "(forged permissions, or a PKI other than this one)"},
      {"Failed verification of the permissions file",
       "refused: a permissions document does not verify against permissions_ca.cert.pem (edited "
       "after signing, or signed by another CA)"},
      {"Not found the identity subject name in permissions file",
       "refused: the permissions document has no grant for this certificate's subject name"},
      {"Error verifying signature",
       "refused: a signed document (governance or permissions) does not verify (edited after "
       "signing, or signed by another CA)"},
      {"Error checking create remote writer",
       "refused a remote writer: the peer's permissions do not allow it to publish on this topic"},
      {"Error checking create remote reader",
       "refused a remote reader: the peer's permissions do not allow it to subscribe to this "
       "topic"},
      {"Error checking creation of local writer",
       "refused a writer of this process: its permissions do not allow it to publish on the topic"},
      {"Error checking creation of local reader",
       "refused a reader of this process: its permissions do not allow it to subscribe to the "
       "topic"},
  };
  for (const auto& r : kReasons) {
    if (m.find(r.fastdds) != std::string::npos) return r.reason;
  }
  static const std::string kPairing = "Security manager returns an error for ";
  if (const size_t at = m.find(kPairing); at != std::string::npos) {
    return EndpointRefusalReason(m.substr(at + kPairing.size()));
  }
  return "";
}

}  // namespace pn4d::wire
