// pn4d discovery: a Fast DDS discovery server, for networks where multicast
// does not reach (pod networks, routed robot networks). Replicas, robots and
// tools given `--discovery-server IP:PORT;IP:PORT` discover each other
// through it; run two (ids 0 and 1) and list both, and discovery survives
// either one stopping. ROS 2 nodes use the same list as ROS_DISCOVERY_SERVER
// (docs/design/fleet.md). Runs until SIGINT or SIGTERM.
#include <signal.h>

#include <iostream>

#include "cli/commands.h"
#include "wire/participant.h"

namespace pn4d::cli {
namespace {

struct DiscoveryArgs {
  int id = 0;
  std::string listen = "0.0.0.0:11811";
  int domain = 0;
};

int Run(const DiscoveryArgs& a) {
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  eprosima::fastdds::dds::DomainParticipant* server = nullptr;
  if (Status st = wire::CreateDiscoveryServer(a.domain, a.id, a.listen, &server); !st.ok()) {
    std::cerr << "pn4d discovery: " << st.message() << "\n";
    return 2;
  }
  std::cerr << "pn4d discovery: server " << a.id << " on " << a.listen << ", domain " << a.domain
            << "\n";
  int sig = 0;
  sigwait(&signals, &sig);
  wire::DeleteParticipant(server);
  std::cerr << "pn4d discovery: stopped\n";
  return 0;
}

Registration reg([](CLI::App& app) {
  auto args = std::make_shared<DiscoveryArgs>();
  CLI::App* cmd = app.add_subcommand(
      "discovery", "Run a Fast DDS discovery server (for networks without multicast)");
  cmd->add_option("--id", args->id, "Server id (its position in every --discovery-server list)")
      ->check(CLI::Range(0, 255))
      ->capture_default_str();
  cmd->add_option("--listen", args->listen, "IP:PORT to listen on")->capture_default_str();
  cmd->add_option("--domain", args->domain, "DDS domain id")->capture_default_str();
  cmd->callback([args]() { SetExitCode(Run(*args)); });
});

}  // namespace
}  // namespace pn4d::cli
