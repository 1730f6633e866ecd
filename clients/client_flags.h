// The DDS flags every pn4d client command shares (domain, profiles file and
// profile, ROS 2 naming), so replay, monitor and batch reach the service the
// same way. Call AddClientFlags while building the CLI, before parsing.
#pragma once

#include <CLI/CLI.hpp>
#include <memory>

#include "clients/client.h"

namespace pn4d::clients {

struct ClientFlags {
  int domain = 0;
  std::string profiles_file;
  std::string profile;
  bool ros_naming = false;
  bool no_fleet_filter = false;
  std::string discovery_servers;
  std::string initial_peers;
  std::string security_dir;
  std::string identity;

  ClientOptions ToOptions(const std::string& name) const;
};

void AddClientFlags(CLI::App* cmd, ClientFlags* flags);

}  // namespace pn4d::clients
