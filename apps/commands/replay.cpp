// palletdock replay: publishes a recording again, with its recorded timing
// (docs/protocol.md, "Recording").
//   palletdock replay --log run.mcap --bind belief=tcp://*:5550 --speed 1 --key keys/estimator --admit keys/planner.pub
#include <cstdio>
#include <memory>
#include <thread>

#include "command_registry.h"
#include "palletdock/nodes/recording.h"

namespace palletdock::apps {
namespace {

struct Options {
  std::string log{};
  std::vector<std::string> binds{};
  double speed{1.0};
  double wait_s{0.5};
  std::string key_prefix{};
  std::vector<std::string> admit{};
  bool insecure{false};
};

int Run(const Options& o) {
  const nodes::McapFile file = nodes::ReadMcap(o.log);
  nodes::SecurityConfig security;
  security.curve = !o.insecure;
  if (security.curve && !o.key_prefix.empty()) security.own = nodes::LoadKeyPair(o.key_prefix);
  for (const std::string& f : o.admit) security.admitted_clients_z85.push_back(nodes::ReadKeyFile(f));
  zmq::context_t context;
  std::unique_ptr<nodes::ZapHandler> zap;
  if (security.curve) zap = std::make_unique<nodes::ZapHandler>(context, security.admitted_clients_z85);
  std::vector<std::unique_ptr<nodes::StreamPublisher>> owned;
  std::map<std::string, nodes::StreamPublisher*> publishers;
  for (const std::string& b : o.binds) {
    const std::size_t eq = b.find('=');
    if (eq == std::string::npos) throw ValidationError("--bind", "expected topic=endpoint, got \"" + b + "\"");
    owned.push_back(std::make_unique<nodes::StreamPublisher>(context, nodes::streams::ByTopic(b.substr(0, eq)),
                                                             b.substr(eq + 1), true, security));
    publishers[b.substr(0, eq)] = owned.back().get();
    std::printf("palletdock replay: %s on %s\n", b.substr(0, eq).c_str(), owned.back()->endpoint().c_str());
  }
  // Subscribers need a moment to connect before the first message (PUB drops otherwise).
  std::this_thread::sleep_for(std::chrono::duration<double>(o.wait_s));
  const std::uint64_t sent = nodes::Replay(file, publishers, o.speed);
  // Sockets close with linger 0: give the last messages the same moment to leave.
  std::this_thread::sleep_for(std::chrono::duration<double>(o.wait_s));
  std::printf("palletdock replay: %llu of %zu messages published from %s\n", static_cast<unsigned long long>(sent),
              file.messages.size(), o.log.c_str());
  return 0;
}

const CommandRegistration kRegistration("replay", [](CLI::App& app, int* exit_code) {
  auto opts = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand("replay", "publish an MCAP recording again");
  cmd->add_option("--log", opts->log, "MCAP file written by palletdock record")->required();
  cmd->add_option("--bind", opts->binds, "topic=endpoint to publish on (repeatable)")->required();
  cmd->add_option("--speed", opts->speed, "time factor (2 = twice as fast; 0 = no waiting)")->capture_default_str();
  cmd->add_option("--wait", opts->wait_s, "seconds to let subscribers connect first (and the last messages leave)")->capture_default_str();
  cmd->add_option("--key", opts->key_prefix, "own CURVE key pair prefix (PREFIX.key), for tcp");
  cmd->add_option("--admit", opts->admit, "admitted client public key files (repeatable)");
  cmd->add_flag("--insecure", opts->insecure, "no CURVE on tcp");
  cmd->callback([opts, exit_code] { *exit_code = Run(*opts); });
});

}  // namespace
}  // namespace palletdock::apps
