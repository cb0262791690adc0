// `palletdock serve` as separate processes over tcp with CURVE: a camera-only simulated
// vehicle with perception, the estimator and the planner, each its own process (the
// built binary, fork/exec). The estimator process is killed and restarted; the planner
// process must command a stop while the newest belief is older than its deadline, pick
// up the restarted estimator without being restarted itself, and plan on the new
// beliefs. Every wait polls with a timeout; nothing sleeps for a fixed time.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <optional>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <utility>
#include <vector>
#include <zmq.hpp>

#include "palletdock/nodes/security.h"
#include "palletdock/nodes/transport.h"

namespace palletdock::nodes {
namespace {
namespace v1 = palletdock::v1;
using namespace std::chrono_literals;

// A free tcp port on 127.0.0.1: bound by a plain socket that is closed before this
// returns. (A throw-away ZeroMQ socket would not do: zmq_close hands the socket to the
// context's reaper, so its port may still accept a connection from this process's own
// subscriber, whose handshake with it then fails.)
int FreePort() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) throw std::runtime_error("socket() failed");
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  socklen_t size = sizeof a;
  const bool ok = bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0 &&
                  getsockname(fd, reinterpret_cast<sockaddr*>(&a), &size) == 0;
  close(fd);
  if (!ok) throw std::runtime_error("no free tcp port on 127.0.0.1");
  return ntohs(a.sin_port);
}

class Process {
 public:
  Process(const std::string& config, const std::string& log) : config_(config), log_(log) { Start(); }
  ~Process() { Stop(SIGKILL); }
  void Start() {
    pid_ = fork();
    if (pid_ == 0) {
      std::freopen(log_.c_str(), "a", stdout);
      std::freopen(log_.c_str(), "a", stderr);
      execl(PALLETDOCK_BINARY, PALLETDOCK_BINARY, "serve", "--config", config_.c_str(), static_cast<char*>(nullptr));
      std::_Exit(127);
    }
  }
  // Sends `signal` and waits (bounded) for the exit; returns the exit status or -1.
  int Stop(int signal) {
    if (pid_ <= 0) return -1;
    kill(pid_, signal);
    int status = 0;
    for (int i = 0; i < 500; ++i) {
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        return status;
      }
      std::this_thread::sleep_for(10ms);
    }
    kill(pid_, SIGKILL);
    waitpid(pid_, &status, 0);
    pid_ = -1;
    return -1;
  }
  std::string Log() const {
    std::ifstream in(log_);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  }

 private:
  std::string config_;
  std::string log_;
  pid_t pid_{-1};
};

void Write(const std::filesystem::path& p, const std::string& text) { std::ofstream(p) << text; }

TEST(ServeProcesses, PlannerStopsOnAStaleBeliefAndResumesOnARestartedEstimator) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / ("palletdock_serve_" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  WriteKeyPair(CurveKeyPair::Generate(), (dir / "service").string());
  const CurveKeyPair client = CurveKeyPair::Generate();
  WriteKeyPair(client, (dir / "client").string());

  zmq::context_t context(1);
  // Each endpoint its own port: the kernel may hand out a port just closed again (a CI
  // run had odometry and beliefs on one port, and the estimator could not bind).
  std::set<int> taken;
  const auto tcp = [&taken] {
    int port = FreePort();
    for (int tries = 0; taken.count(port) != 0 && tries < 100; ++tries) port = FreePort();
    if (!taken.insert(port).second) throw std::runtime_error("no distinct free tcp port on 127.0.0.1");
    return "tcp://127.0.0.1:" + std::to_string(port);
  };
  const std::string observations = tcp(), beliefs = tcp(), odometry = tcp(), commands = tcp(), heartbeats = tcp();
  const std::string common = "\"scenario\": \"" + std::string(PALLETDOCK_SOURCE_DIR) +
                             "/scenarios/default.json\", \"security\": {\"key\": \"service\", \"admitted\": [\"client.pub\"]},";
  Write(dir / "sensing.json", "{" + common + R"( "streams": {"frames": "inproc://frames", "observations": ")" +
                                   observations + R"(", "odometry": ")" + odometry + R"(", "beliefs": ")" + beliefs +
                                   R"("}, "nodes": {"vehicle": {"drive": false}, "perception": {}}})");
  Write(dir / "estimator.json", "{" + common + R"( "streams": {"observations": ")" + observations +
                                     R"(", "odometry": ")" + odometry + R"(", "beliefs": ")" + beliefs +
                                     R"("}, "nodes": {"estimator": {"heartbeats": ")" + heartbeats + R"("}}})");
  Write(dir / "planner.json", "{" + common + R"( "streams": {"beliefs": ")" + beliefs + R"(", "commands": ")" +
                                   commands + R"("}, "nodes": {"planner": {"policy": "paper", "deadline_s": 0.5, "watch": [")" +
                                   heartbeats + R"("]}}})");

  // The test listens to the planner's commands as an admitted CURVE client.
  const std::string public_key = ReadKeyFile((dir / "service.pub").string());
  SecurityConfig as_client{true, client, public_key, {}};
  StreamSubscriber listener(context, streams::PostureCommands(), commands, false, as_client);

  Process planner((dir / "planner.json").string(), (dir / "planner.log").string());
  Process estimator((dir / "estimator.json").string(), (dir / "estimator.log").string());
  Process sensing((dir / "sensing.json").string(), (dir / "sensing.log").string());

  // Waits (bounded) for a command that satisfies `want`.
  const auto wait_for = [&](const std::function<bool(const v1::PostureCommand&)>& want, std::chrono::seconds limit) {
    const auto end = std::chrono::steady_clock::now() + limit;
    while (std::chrono::steady_clock::now() < end) {
      const std::optional<v1::Envelope> e = listener.Receive(100ms);
      if (e && e->has_posture_command() && want(e->posture_command())) return std::optional(e->posture_command());
    }
    return std::optional<v1::PostureCommand>{};
  };
  const auto planned = [](const v1::PostureCommand& c) {
    return c.decision() != v1::DECISION_STOP && c.belief_sequence() > 0;
  };

  // 1. The three processes find each other: the planner plans on beliefs of frames.
  const std::optional<v1::PostureCommand> first = wait_for(planned, 60s);
  ASSERT_TRUE(first) << "no plan from the planner process\n" << planner.Log() << estimator.Log() << sensing.Log();
  // The planner must have seen this estimator's heartbeat before it dies, or the new
  // process's heartbeat is its first sight of an estimator, not a restart (under load the
  // first plan can come before the first heartbeat).
  {
    const auto seen_by = std::chrono::steady_clock::now() + 20s;
    while (planner.Log().find("peer estimator first_seen") == std::string::npos &&
           std::chrono::steady_clock::now() < seen_by)
      listener.Receive(100ms);
    ASSERT_NE(planner.Log().find("peer estimator first_seen"), std::string::npos) << planner.Log();
  }

  // 2. The estimator dies: the newest belief gets older than the deadline and the
  // planner commands a stop that says why.
  EXPECT_NE(estimator.Stop(SIGKILL), -1);
  const std::optional<v1::PostureCommand> stop = wait_for(
      [](const v1::PostureCommand& c) {
        return c.decision() == v1::DECISION_STOP && c.reason().find("more than the deadline") != std::string::npos;
      },
      20s);
  ASSERT_TRUE(stop) << planner.Log();
  const std::uint64_t before_restart = stop->belief_sequence();
  EXPECT_GE(before_restart, first->belief_sequence());

  // 3. A new estimator process on the same endpoints: the planner (not restarted)
  // resumes on beliefs of frames after the restart.
  estimator.Start();
  const std::optional<v1::PostureCommand> resumed = wait_for(
      [&](const v1::PostureCommand& c) { return c.decision() != v1::DECISION_STOP && c.belief_sequence() > before_restart; },
      60s);
  ASSERT_TRUE(resumed) << planner.Log() << estimator.Log();
  // The planner saw the estimator's new incarnation through its heartbeats.
  const auto end = std::chrono::steady_clock::now() + 10s;
  while (planner.Log().find("peer estimator restarted") == std::string::npos && std::chrono::steady_clock::now() < end)
    listener.Receive(100ms);
  EXPECT_NE(planner.Log().find("peer estimator restarted"), std::string::npos) << planner.Log() << estimator.Log();

  // 4. SIGTERM stops every process cleanly (exit status 0).
  for (Process* p : {&sensing, &estimator, &planner}) {
    const int status = p->Stop(SIGTERM);
    EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "status " << status << "\n" << p->Log();
  }
  std::filesystem::remove_all(dir);
}

// Runs `palletdock serve --config FILE` to its end (bounded) and returns its exit status
// and output.
std::pair<int, std::string> RunServe(const std::filesystem::path& config) {
  const std::string log = config.string() + ".log";
  Process p(config.string(), log);
  int status = -1;
  for (int i = 0; i < 1000 && status == -1; ++i) {
    std::this_thread::sleep_for(10ms);
    std::ifstream in(log);
    std::stringstream ss;
    ss << in.rdbuf();
    if (ss.str().find("palletdock: error") != std::string::npos) status = p.Stop(0);
  }
  return {status, p.Log()};
}

TEST(ServeConfig, ABadConfigIsRefusedWithTheFieldNamed) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("palletdock_serve_config_" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  const std::string scenario = "\"scenario\": \"" + std::string(PALLETDOCK_SOURCE_DIR) + "/scenarios/default.json\"";
  const std::vector<std::pair<std::string, std::string>> cases{
      {"{" + scenario + R"(, "streams": {"beliefs": "inproc://b"}, "nodes": {"planer": {}}})", "config.nodes.planer: unknown field"},
      {"{" + scenario + R"(, "streams": {"beliefs": "inproc://b", "commands": "inproc://c"}, "nodes": {"planner": {"deadline_s": -1}}})",
       "config.nodes.planner.deadline_s: must be positive and finite (-1)"},
      {"{" + scenario + R"(, "streams": {"beliefs": "udp://x"}, "nodes": {"planner": {}}})", "config.streams.beliefs: \"udp://x\" is not an endpoint"},
      {"{" + scenario + R"(, "streams": {"beliefs": "inproc://b"}, "nodes": {"planner": {}}})", "config.streams.commands: missing (the planner node publishes it)"},
      {"{" + scenario + R"(, "streams": {"beliefs": "tcp://127.0.0.1:1", "commands": "inproc://c"}, "nodes": {"planner": {}}})",
       "config.security.key: missing"},
      {"{" + scenario + R"(, "streams": {"beliefs": "inproc://b", "commands": "inproc://c"}, "nodes": {"planner": {"policy": 7}}})",
       "config.nodes.planner.policy: expected a string, got number 7"},
  };
  for (std::size_t i = 0; i < cases.size(); ++i) {
    const std::filesystem::path f = dir / ("bad" + std::to_string(i) + ".json");
    Write(f, cases[i].first);
    const auto [status, output] = RunServe(f);
    EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 1) << cases[i].first << "\n" << output;
    EXPECT_NE(output.find(cases[i].second), std::string::npos) << "expected \"" << cases[i].second << "\" in\n" << output;
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace palletdock::nodes
