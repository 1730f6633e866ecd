// pn4d monitor: a live table of pn4d-serve's streams — label, confidence,
// latency, drops — refreshed from its telemetry, with the latest label per
// stream from the labels topic.
#include <unistd.h>

#include <chrono>
#include <condition_variable>
#include <iostream>
#include <mutex>
#include <thread>

#include "cli/commands.h"
#include "clients/client_flags.h"
#include "clients/monitor_table.h"
#include "common/clock.h"

namespace pn4d::cli {
namespace {

struct MonitorArgs {
  clients::ClientFlags flags;
  int count = 0;
  int timeout_s = 30;
  bool no_labels = false;
};

Registration reg([](CLI::App& app) {
  auto a = std::make_shared<MonitorArgs>();
  CLI::App* cmd =
      app.add_subcommand("monitor", "Live per-stream table of pn4d-serve (telemetry and labels)");
  clients::AddClientFlags(cmd, &a->flags);
  cmd->add_option("--count", a->count, "Exit after this many reports (0: run until Ctrl-C)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->add_option("--timeout", a->timeout_s, "Give up when no report comes for this long (s)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_flag("--no-labels", a->no_labels, "Do not subscribe to labels (telemetry only)");
  cmd->callback([a]() {
    std::unique_ptr<clients::Client> client;
    clients::ClientOptions options = a->flags.ToOptions("pn4d-monitor");
    options.publish_frames = false;  // an operator tool: no frames
    Status st = clients::Client::Create(options, &client);
    if (!st.ok()) {
      std::cerr << "pn4d monitor: " << st.ToString() << "\n";
      SetExitCode(1);
      return;
    }
    std::mutex mu;
    std::condition_variable cv;
    std::map<std::string, clients::LastLabel> last;
    std::vector<msg::Telemetry> reports;
    // A fleet: every replica's latest report, and the moves the labels show.
    std::map<std::string, msg::Telemetry> latest;
    clients::StreamMoves moves;
    if (!a->no_labels) {
      st = client->SubscribeLabels([&](const msg::FrameLabels& l) {
        std::lock_guard lock(mu);
        last[l.stream_id()] = clients::LastLabel{l.action_name(), l.action_label(), l.confidence(),
                                                 static_cast<int>(l.status())};
        moves.Observe(l, SteadyNs());
      });
    }
    if (st.ok()) {
      st = client->SubscribeTelemetry([&](const msg::Telemetry& t) {
        std::lock_guard lock(mu);
        reports.push_back(t);
        latest[t.service_id()] = t;
        cv.notify_all();
      });
    }
    if (!st.ok()) {
      std::cerr << "pn4d monitor: " << st.ToString() << "\n";
      SetExitCode(1);
      return;
    }
    const bool tty = isatty(1);
    int shown = 0;
    while (a->count == 0 || shown < a->count) {
      std::unique_lock lock(mu);
      if (!cv.wait_for(lock, std::chrono::seconds(a->timeout_s),
                       [&] { return !reports.empty(); })) {
        std::cerr << "pn4d monitor: no telemetry from pn4d-serve within " << a->timeout_s
                  << " s (check --domain and --dds-profile)\n";
        client->UnsubscribeLabels();
        SetExitCode(1);
        return;
      }
      msg::Telemetry t = reports.back();
      reports.clear();
      const std::string table =
          clients::FormatMonitorTable(t, last) + clients::FormatFleet(latest, moves);
      lock.unlock();
      if (tty) std::cout << "\x1b[H\x1b[2J";  // redraw in place on a terminal
      std::cout << table << std::flush;
      if (!tty) std::cout << "\n";
      ++shown;
      if (t.final_report()) break;
    }
    client->UnsubscribeLabels();
  });
});

}  // namespace
}  // namespace pn4d::cli
