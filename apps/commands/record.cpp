// palletdock record: subscribes to streams and writes every valid message to an MCAP
// file (docs/protocol.md, "Recording").
//   palletdock record --out run.mcap --stream belief=tcp://host:5550 --stream observation=tcp://host:5551
//                     --duration 60 --key keys/recorder --server-key keys/estimator.pub
#include <csignal>
#include <cstdio>

#include "command_registry.h"
#include "palletdock/nodes/recording.h"

namespace palletdock::apps {
namespace {

struct Options {
  std::string out{};
  std::vector<std::string> streams{};
  double duration_s{10.0};
  std::string key_prefix{};
  std::string server_key{};
  bool insecure{false};
};

volatile std::sig_atomic_t g_stop = 0;

int Run(const Options& o) {
  std::vector<nodes::RecordedStream> streams;
  for (const std::string& s : o.streams) {
    const std::size_t eq = s.find('=');
    if (eq == std::string::npos) throw ValidationError("--stream", "expected topic=endpoint, got \"" + s + "\"");
    streams.push_back({nodes::streams::ByTopic(s.substr(0, eq)), s.substr(eq + 1)});
  }
  nodes::SecurityConfig security;
  security.curve = !o.insecure;
  if (security.curve) {
    for (const auto& s : streams)
      if (nodes::NeedsSecurity(s.endpoint) && (o.key_prefix.empty() || o.server_key.empty()))
        throw ValidationError("--key/--server-key", "tcp stream " + s.spec.topic +
                                                        " is CURVE-secured: give --key PREFIX and --server-key FILE.pub "
                                                        "(or --insecure)");
    if (!o.key_prefix.empty()) security.own = nodes::LoadKeyPair(o.key_prefix);
    if (!o.server_key.empty()) security.server_public_z85 = nodes::ReadKeyFile(o.server_key);
  }
  zmq::context_t context;
  nodes::Recorder recorder(context, streams, security, o.out);
  std::signal(SIGINT, [](int) { g_stop = 1; });
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(o.duration_s);
  while (!g_stop && std::chrono::steady_clock::now() < end) recorder.RecordFor(std::chrono::milliseconds(100));
  recorder.Close();
  std::printf("palletdock record: %llu messages to %s\n", static_cast<unsigned long long>(recorder.messages()),
              o.out.c_str());
  const auto stats = recorder.inbound_stats();
  for (std::size_t i = 0; i < stats.size(); ++i)
    if (stats[i].rejected > 0)
      std::printf("  %s: %llu rejected, last: %s\n", streams[i].spec.topic.c_str(),
                  static_cast<unsigned long long>(stats[i].rejected), stats[i].last_error.c_str());
  return 0;
}

const CommandRegistration kRegistration("record", [](CLI::App& app, int* exit_code) {
  auto opts = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand("record", "record streams to an MCAP file");
  cmd->add_option("--out", opts->out, "MCAP file to write")->required();
  cmd->add_option("--stream", opts->streams, "topic=endpoint to subscribe to (repeatable)")->required();
  cmd->add_option("--duration", opts->duration_s, "seconds to record (Ctrl-C stops early)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--key", opts->key_prefix, "own CURVE key pair prefix (PREFIX.key)");
  cmd->add_option("--server-key", opts->server_key, "the publishers' CURVE public key file");
  cmd->add_flag("--insecure", opts->insecure, "no CURVE on tcp");
  cmd->callback([opts, exit_code] { *exit_code = Run(*opts); });
});

}  // namespace
}  // namespace palletdock::apps
