#include "wire/security.h"

#include <openssl/err.h>
#include <openssl/pem.h>
#include <openssl/pkcs7.h>
#include <openssl/x509.h>
#include <openssl/x509_vfy.h>
#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <fastdds/dds/log/Log.hpp>

#include <algorithm>
#include <cstdio>
#include <filesystem>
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

// Remote endpoints by GUID, as discovery reported them: Fast DDS's line
// for a refused remote endpoint names only its GUID.
class RemoteEndpoints {
 public:
  static RemoteEndpoints& Get() {
    static RemoteEndpoints* r = new RemoteEndpoints();
    return *r;
  }
  void Note(const eprosima::fastrtps::rtps::GUID_t& guid, const std::string& what) {
    std::ostringstream key;
    key << guid;
    std::lock_guard lock(mu_);
    if (by_guid_.size() >= kMaxEndpoints) by_guid_.clear();  // bounded; only names are lost
    by_guid_[key.str()] = what;
  }
  // "writer on pn4d/replicas" for a line that names the endpoint's GUID.
  std::string Find(const std::string& line) {
    std::lock_guard lock(mu_);
    for (const auto& [guid, what] : by_guid_) {
      if (line.find(guid) != std::string::npos) return what;
    }
    return "";
  }

 private:
  static constexpr size_t kMaxEndpoints = 4096;
  std::mutex mu_;
  std::map<std::string, std::string> by_guid_;
};

class DiscoveryNotes : public dds::DomainParticipantListener {
 public:
  void on_publisher_discovery(dds::DomainParticipant*,
                              eprosima::fastrtps::rtps::WriterDiscoveryInfo&& info) override {
    RemoteEndpoints::Get().Note(info.info.guid(),
                                "writer on " + std::string(info.info.topicName().c_str()));
  }
  void on_subscriber_discovery(dds::DomainParticipant*,
                               eprosima::fastrtps::rtps::ReaderDiscoveryInfo&& info) override {
    RemoteEndpoints::Get().Note(info.info.guid(),
                                "reader on " + std::string(info.info.topicName().c_str()));
  }
};

class SecurityLogConsumer : public dds::LogConsumer {
 public:
  void Consume(const dds::Log::Entry& e) override {
    const std::string category = e.context.category != nullptr ? e.context.category : "";
    const bool security = category.find("SECURITY") != std::string::npos;
    // Warnings are shown for security only (Fast DDS's default shows none),
    // and not the one every secure match logs while keys are exchanged.
    if (e.kind != dds::Log::Kind::Error &&
        (!security || e.message.find("No key material yet") != std::string::npos)) {
      return;
    }
    const char* kind = e.kind == dds::Log::Kind::Error ? "error" : "warning";
    std::string reason = SecurityRefusalReason(e.message);
    if (!reason.empty() &&
        e.message.find("Security manager returns an error for") != std::string::npos) {
      const std::string endpoint = RemoteEndpoints::Get().Find(e.message);
      if (!endpoint.empty()) reason += " (the peer's " + endpoint + ")";
    }
    if (!reason.empty()) {
      std::fprintf(stderr, "pn4d security: %s [Fast DDS %s %s: %s]\n", reason.c_str(),
                   category.c_str(), kind, e.message.c_str());
    } else if (security) {
      std::fprintf(stderr, "pn4d security: Fast DDS %s %s: %s\n", category.c_str(), kind,
                   e.message.c_str());
    } else {
      std::fprintf(stderr, "Fast DDS %s %s: %s\n", category.c_str(), kind, e.message.c_str());
    }
    std::fflush(stderr);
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

void InstallSecurityLog() {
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
      {"Security manager returns an error for writer",
       "refused a remote writer: the peer may not publish on this topic (its permissions, or its "
       "governance, do not match)"},
      {"Security manager returns an error for reader",
       "refused a remote reader: the peer may not subscribe to this topic (its permissions, or its "
       "governance, do not match)"},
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
  return "";
}

}  // namespace pn4d::wire
