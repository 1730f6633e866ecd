#include "clients/client_flags.h"

#include "common/data_path.h"

namespace pn4d::clients {

void AddClientFlags(CLI::App* cmd, ClientFlags* f) {
  cmd->add_option("--domain", f->domain, "DDS domain id")->capture_default_str();
  cmd->add_option("--dds-profiles", f->profiles_file,
                  "Fast DDS XML profiles (default: config/dds/pn4d_profiles.xml when present)");
  cmd->add_option("--dds-profile", f->profile, "Participant profile in that file (pn4d_default)");
  cmd->add_flag("--ros-naming", f->ros_naming, "The service runs with ROS 2 naming");
  cmd->add_option("--discovery-server", f->discovery_servers,
                  "Discover through these Fast DDS discovery servers (IP:PORT;IP:PORT, as "
                  "ROS_DISCOVERY_SERVER), not multicast");
  cmd->add_option("--initial-peers", f->initial_peers,
                  "Also announce to these peers by unicast (IP[:PORT];IP[:PORT]): static set-ups, "
                  "networks without multicast");
  cmd->add_flag("--no-fleet-filter", f->no_fleet_filter,
                "Publish frames as a DDS node without pn4d's fleet filter does (a ROS 2 robot): "
                "every fleet replica receives every frame (docs/design/fleet.md)");
  cmd->add_option("--security", f->security_dir,
                  "DDS Security from this scripts/pki.sh directory, as --identity "
                  "(docs/design/security.md)");
  cmd->add_option("--identity", f->identity,
                  "Identity in the --security directory (identities/NAME)");
}

ClientOptions ClientFlags::ToOptions(const std::string& name) const {
  ClientOptions o;
  o.domain_id = domain;
  o.profiles_file = profiles_file;
  o.profile = profile;
  if (o.profiles_file.empty()) o.profiles_file = FindDataFile("config/dds/pn4d_profiles.xml");
  if (!o.profiles_file.empty() && o.profile.empty()) o.profile = "pn4d_default";
  o.name = name;
  o.topics.set_ros_naming(ros_naming);
  o.fleet_filter = !no_fleet_filter;
  o.discovery_servers = discovery_servers;
  o.initial_peers = initial_peers;
  o.security.dir = security_dir;
  o.security.identity = identity;
  return o;
}

}  // namespace pn4d::clients
