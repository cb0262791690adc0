// palletdock serve --config F: runs any subset of the nodes (vehicle, perception,
// estimator, planner) in one process, with the endpoints of the config: inproc:// between
// nodes of one process, tcp:// between processes or machines (CURVE on by default).
// docs/protocol.md ("Running the nodes") describes the config; scenarios/serve/ has examples.
#include <atomic>
#include <cerrno>
#include <cmath>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <zmq.hpp>

#include "command_registry.h"
#include "palletdock/estimator/estimator.h"
#include "palletdock/mission/mission.h"
#include "palletdock/nodes/estimator_node.h"
#include "palletdock/nodes/perception_node.h"
#include "palletdock/nodes/planner_node.h"
#include "palletdock/nodes/sim_vehicle_node.h"

namespace palletdock::apps {
namespace {
namespace v1 = palletdock::v1;
using nlohmann::json;

std::atomic<int> g_signal{0};
extern "C" void OnSignal(int s) { g_signal.store(s); }

// ---- strict reading of the config: every error names the field

std::string TypeName(const json& j) { return j.type_name(); }

void CheckKeys(const json& obj, const std::string& path, const std::set<std::string>& allowed) {
  if (!obj.is_object()) throw ValidationError(path, "expected an object, got " + TypeName(obj));
  for (const auto& [key, value] : obj.items())
    if (!allowed.count(key)) {
      std::string list;
      for (const std::string& a : allowed) list += (list.empty() ? "" : ", ") + a;
      throw ValidationError(path + "." + key, "unknown field (known: " + list + ")");
    }
}

const json* Find(const json& obj, const std::string& key) {
  const auto it = obj.find(key);
  return it == obj.end() ? nullptr : &*it;
}

std::string Str(const json& obj, const std::string& path, const std::string& key, std::optional<std::string> def) {
  const json* v = Find(obj, key);
  if (v == nullptr) {
    if (!def) throw ValidationError(path + "." + key, "missing");
    return *def;
  }
  if (!v->is_string()) throw ValidationError(path + "." + key, "expected a string, got " + TypeName(*v) + " " + v->dump());
  return v->get<std::string>();
}

double Num(const json& obj, const std::string& path, const std::string& key, double def) {
  const json* v = Find(obj, key);
  if (v == nullptr) return def;
  if (!v->is_number()) throw ValidationError(path + "." + key, "expected a number, got " + TypeName(*v) + " " + v->dump());
  return v->get<double>();
}

bool Bool(const json& obj, const std::string& path, const std::string& key, bool def) {
  const json* v = Find(obj, key);
  if (v == nullptr) return def;
  if (!v->is_boolean()) throw ValidationError(path + "." + key, "expected true or false, got " + v->dump());
  return v->get<bool>();
}

std::uint64_t Count(const json& obj, const std::string& path, const std::string& key, std::uint64_t def) {
  const json* v = Find(obj, key);
  if (v == nullptr) return def;
  if (!v->is_number_unsigned()) throw ValidationError(path + "." + key, "expected a non-negative integer, got " + v->dump());
  return v->get<std::uint64_t>();
}

void CheckEndpoint(const std::string& e, const std::string& field) {
  for (const char* scheme : {"inproc://", "tcp://", "ipc://"})
    if (e.rfind(scheme, 0) == 0 && e.size() > std::string(scheme).size()) return;
  throw ValidationError(field, "\"" + e + "\" is not an endpoint (inproc://NAME, tcp://HOST:PORT, ipc://PATH)");
}

// A stream's endpoint: the same string for both ends, or {"bind": ..., "connect": ...}
// (e.g. tcp://*:5551 and tcp://vehicle-host:5551).
struct Endpoint {
  std::string bind{};
  std::string connect{};
};

Endpoint ReadEndpoint(const json& v, const std::string& field) {
  Endpoint e;
  if (v.is_string()) {
    e.bind = e.connect = v.get<std::string>();
  } else if (v.is_object()) {
    CheckKeys(v, field, {"bind", "connect"});
    e.bind = Str(v, field, "bind", std::nullopt);
    e.connect = Str(v, field, "connect", std::nullopt);
  } else {
    throw ValidationError(field, "expected an endpoint string or {\"bind\", \"connect\"}, got " + v.dump());
  }
  CheckEndpoint(e.bind, field);
  CheckEndpoint(e.connect, field);
  return e;
}

const std::set<std::string> kStreams{"frames", "observations", "beliefs", "odometry", "commands", "plans", "plan_service"};
const std::set<std::string> kNodes{"vehicle", "perception", "estimator", "planner"};

struct NodeConfig {
  json body{};
  std::string heartbeats{};            // bind
  std::vector<std::string> watch{};    // connect
};

struct ServeConfig {
  std::filesystem::path dir{};
  std::string scenario{};
  std::uint64_t seed{1};
  bool curve{true};
  std::string key{};                  // prefix of the deployment key pair
  std::vector<std::string> admitted{};  // public key files of further clients
  std::map<std::string, Endpoint> streams{};
  std::map<std::string, NodeConfig> nodes{};
};

std::string Resolve(const std::filesystem::path& dir, const std::string& p) {
  const std::filesystem::path path(p);
  return path.is_absolute() ? p : (dir / path).lexically_normal().string();
}

ServeConfig ReadConfig(const std::string& file) {
  std::ifstream in(file);
  if (!in) throw ValidationError("config", "cannot open \"" + file + "\"");
  json j;
  try {
    j = json::parse(in);
  } catch (const json::parse_error& e) {
    throw ValidationError("config", "\"" + file + "\" is not JSON: " + e.what());
  }
  CheckKeys(j, "config", {"scenario", "seed", "security", "streams", "nodes"});
  ServeConfig c;
  c.dir = std::filesystem::absolute(file).parent_path();
  c.scenario = Resolve(c.dir, Str(j, "config", "scenario", std::nullopt));
  c.seed = Count(j, "config", "seed", 1);
  if (const json* s = Find(j, "security")) {
    CheckKeys(*s, "config.security", {"curve", "key", "admitted"});
    c.curve = Bool(*s, "config.security", "curve", true);
    if (Find(*s, "key")) c.key = Resolve(c.dir, Str(*s, "config.security", "key", std::nullopt));
    if (const json* a = Find(*s, "admitted")) {
      if (!a->is_array()) throw ValidationError("config.security.admitted", "expected an array of .pub files, got " + a->dump());
      for (std::size_t i = 0; i < a->size(); ++i) {
        const std::string f = "config.security.admitted[" + std::to_string(i) + "]";
        if (!(*a)[i].is_string()) throw ValidationError(f, "expected a file name, got " + (*a)[i].dump());
        c.admitted.push_back(Resolve(c.dir, (*a)[i].get<std::string>()));
      }
    }
  }
  const json* streams = Find(j, "streams");
  if (streams == nullptr) throw ValidationError("config.streams", "missing");
  CheckKeys(*streams, "config.streams", kStreams);
  for (const auto& [name, v] : streams->items()) c.streams[name] = ReadEndpoint(v, "config.streams." + name);
  const json* nodes = Find(j, "nodes");
  if (nodes == nullptr) throw ValidationError("config.nodes", "missing");
  CheckKeys(*nodes, "config.nodes", kNodes);
  if (nodes->empty()) throw ValidationError("config.nodes", "empty: name at least one of vehicle, perception, estimator, planner");
  for (const auto& [name, v] : nodes->items()) {
    const std::string path = "config.nodes." + name;
    if (!v.is_object()) throw ValidationError(path, "expected an object, got " + v.dump());
    NodeConfig n;
    n.body = v;
    if (const json* h = Find(v, "heartbeats")) n.heartbeats = ReadEndpoint(*h, path + ".heartbeats").bind;
    if (const json* w = Find(v, "watch")) {
      if (!w->is_array()) throw ValidationError(path + ".watch", "expected an array of endpoints, got " + w->dump());
      for (std::size_t i = 0; i < w->size(); ++i)
        n.watch.push_back(ReadEndpoint((*w)[i], path + ".watch[" + std::to_string(i) + "]").connect);
    }
    c.nodes[name] = n;
  }
  return c;
}

// The endpoint of `stream` for `node`'s role; a required stream that is missing is an error.
std::string Bind(const ServeConfig& c, const std::string& stream, const std::string& node, bool required = true) {
  const auto it = c.streams.find(stream);
  if (it == c.streams.end()) {
    if (!required) return "";
    throw ValidationError("config.streams." + stream, "missing (the " + node + " node publishes it)");
  }
  return it->second.bind;
}
std::string Connect(const ServeConfig& c, const std::string& stream, const std::string& node, bool required = true) {
  const auto it = c.streams.find(stream);
  if (it == c.streams.end()) {
    if (!required) return "";
    throw ValidationError("config.streams." + stream, "missing (the " + node + " node subscribes to it)");
  }
  return it->second.connect;
}

double SharedClock() {
  // CLOCK_MONOTONIC: one clock for every process on the machine (the docking clock).
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

struct Options {
  std::string config{};
  double duration_s{0.0};
};

int Run(const Options& o) {
  const ServeConfig c = ReadConfig(o.config);
  const Scenario sc = LoadScenario(c.scenario);

  // Security: one deployment key pair for palletdock's own sockets (server and client
  // side), and the public keys of further admitted clients.
  bool any_tcp = false;
  for (const auto& [name, e] : c.streams) any_tcp = any_tcp || nodes::NeedsSecurity(e.bind);
  for (const auto& [name, n] : c.nodes) any_tcp = any_tcp || nodes::NeedsSecurity(n.heartbeats);
  nodes::SecurityConfig security;
  security.curve = c.curve;
  if (c.curve && any_tcp) {
    if (c.key.empty())
      throw ValidationError("config.security.key",
                            "missing: tcp endpoints are CURVE-encrypted unless config.security.curve is false; "
                            "write a pair with `palletdock keygen --out PREFIX` and give PREFIX");
    security.own = nodes::LoadKeyPair(c.key);
    security.server_public_z85 = security.own.public_z85;
    security.admitted_clients_z85.push_back(security.own.public_z85);
    for (const std::string& f : c.admitted) security.admitted_clients_z85.push_back(nodes::ReadKeyFile(f));
  }

  zmq::context_t context(1);
  std::optional<nodes::ZapHandler> zap;
  if (c.curve && any_tcp) zap.emplace(context, security.admitted_clients_z85);
  auto node_options = [&](const std::string& name) {
    nodes::NodeOptions n;
    n.name = name;
    n.security = security;
    n.clock = SharedClock;
    return n;
  };

  // The libraries the nodes adapt (kept alive for the nodes' lifetime).
  std::unique_ptr<mission::Trial> trial;
  std::unique_ptr<perception::Perception> perception;
  std::unique_ptr<MeasurementModel> model;
  std::unique_ptr<estimator::Estimator> estimator;
  std::unique_ptr<planner::WorldModel> world;
  std::unique_ptr<nodes::EstimatorNode> estimator_node;
  std::unique_ptr<nodes::PlannerNode> planner_node;
  std::unique_ptr<nodes::SimVehicleNode> vehicle_node;
  std::unique_ptr<nodes::PerceptionNode> perception_node;
  std::vector<nodes::Node*> spun;

  // Construction order estimator, planner, vehicle, perception: for inproc streams
  // every publisher of a conflated stream binds before its subscribers connect.
  if (const auto it = c.nodes.find("estimator"); it != c.nodes.end()) {
    const std::string path = "config.nodes.estimator";
    CheckKeys(it->second.body, path, {"prior", "republish_period_s", "heartbeats", "watch"});
    const std::string prior = Str(it->second.body, path, "prior", std::string("scenario"));
    if (prior != "scenario" && prior != "none")
      throw ValidationError(path + ".prior", "\"" + prior + "\" is neither \"scenario\" nor \"none\"");
    const double republish = Num(it->second.body, path, "republish_period_s", 0.2);
    if (!(republish >= 0.0)) throw ValidationError(path + ".republish_period_s", "must be >= 0 (" + FormatNumber(republish) + ")");
    model = std::make_unique<MeasurementModel>(sc.MakeMeasurementModel());
    estimator = std::make_unique<estimator::Estimator>(
        estimator::EstimatorOptions{}, prior == "scenario" ? std::optional<Gaussian3>(sc.initial.Prior()) : std::nullopt,
        model.get(), 0.0);
    estimator_node = std::make_unique<nodes::EstimatorNode>(
        context, node_options("estimator"),
        nodes::EstimatorNodeEndpoints{Connect(c, "observations", "estimator"), Connect(c, "odometry", "estimator"),
                                      Bind(c, "beliefs", "estimator"), it->second.heartbeats},
        *estimator, republish);
    spun.push_back(&estimator_node->node());
    std::printf("estimator: observations <- %s, odometry <- %s, beliefs -> %s\n",
                Connect(c, "observations", "").c_str(), Connect(c, "odometry", "").c_str(), Bind(c, "beliefs", "").c_str());
  }
  if (const auto it = c.nodes.find("planner"); it != c.nodes.end()) {
    const std::string path = "config.nodes.planner";
    CheckKeys(it->second.body, path, {"policy", "deadline_s", "command_period_s", "heartbeats", "watch"});
    nodes::PlannerNodeOptions po;
    po.policy = Str(it->second.body, path, "policy", po.policy);
    po.deadline_s = Num(it->second.body, path, "deadline_s", po.deadline_s);
    po.command_period_s = Num(it->second.body, path, "command_period_s", po.command_period_s);
    if (po.command_period_s <= 0.0)
      throw ValidationError(path + ".command_period_s", "must be > 0 in a service (" + FormatNumber(po.command_period_s) + ")");
    try {
      po.Validate();
    } catch (const ValidationError& e) {
      throw ValidationError("config.nodes." + e.field(), std::string(e.what()).substr(e.field().size() + 2));
    }
    world = std::make_unique<planner::WorldModel>(sc);
    planner_node = std::make_unique<nodes::PlannerNode>(
        context, node_options("planner"), po,
        nodes::PlannerNodeEndpoints{Connect(c, "beliefs", "planner"), Bind(c, "commands", "planner"),
                                    Bind(c, "plans", "planner", false), Bind(c, "plan_service", "planner", false),
                                    it->second.heartbeats},
        *world);
    spun.push_back(&planner_node->node());
    std::printf("planner (%s, deadline %.3g s): beliefs <- %s, commands -> %s, plan service %s\n", po.policy.c_str(),
                po.deadline_s, Connect(c, "beliefs", "").c_str(), Bind(c, "commands", "").c_str(),
                planner_node->plan_server() ? planner_node->plan_server()->endpoint().c_str() : "(none)");
  }
  if (const auto it = c.nodes.find("vehicle"); it != c.nodes.end()) {
    const std::string path = "config.nodes.vehicle";
    CheckKeys(it->second.body, path, {"time_scale", "drive", "first_frames", "heartbeats", "watch"});
    nodes::SimVehicleNodeOptions vo;
    vo.fps = sc.camera.fps;
    vo.stop_overhead_s = sc.vehicle.stop_overhead_s;
    vo.time_scale = Num(it->second.body, path, "time_scale", 1.0);
    vo.drive = Bool(it->second.body, path, "drive", true);
    vo.first_frames = static_cast<int>(Count(it->second.body, path, "first_frames", 1));
    try {
      vo.Validate();
    } catch (const ValidationError& e) {
      throw ValidationError("config.nodes." + e.field(), std::string(e.what()).substr(e.field().size() + 2));
    }
    trial = std::make_unique<mission::Trial>(sc, c.seed);
    const std::uint64_t seed = c.seed;
    vehicle_node = std::make_unique<nodes::SimVehicleNode>(
        context, node_options("vehicle"), vo,
        nodes::SimVehicleNodeEndpoints{Connect(c, "commands", "vehicle", vo.drive), Bind(c, "frames", "vehicle"),
                                       Bind(c, "odometry", "vehicle"), it->second.heartbeats},
        trial->renderer, trial->vehicle, trial->X_WP, [seed](std::uint64_t i) { return mission::TrialFrameSeed(seed, i); });
    vehicle_node->node().Every(0.002, [&] { vehicle_node->Tick(); });
    spun.push_back(&vehicle_node->node());
    std::printf("vehicle (seed %llu, %s, time scale %.3g): frames -> %s, odometry -> %s, commands <- %s\n",
                static_cast<unsigned long long>(c.seed), vo.drive ? "driving" : "camera only", vo.time_scale,
                Bind(c, "frames", "").c_str(), Bind(c, "odometry", "").c_str(), Connect(c, "commands", "", false).c_str());
  }
  if (const auto it = c.nodes.find("perception"); it != c.nodes.end()) {
    CheckKeys(it->second.body, "config.nodes.perception", {"heartbeats", "watch"});
    perception = std::make_unique<perception::Perception>(sc.camera, sc.pallet, sc.sensor_noise);
    perception_node = std::make_unique<nodes::PerceptionNode>(
        context, node_options("perception"),
        nodes::PerceptionNodeEndpoints{Connect(c, "frames", "perception"), Connect(c, "beliefs", "perception", false),
                                       Bind(c, "observations", "perception"), it->second.heartbeats},
        *perception);
    spun.push_back(&perception_node->node());
    std::printf("perception: frames <- %s, beliefs <- %s, observations -> %s\n", Connect(c, "frames", "").c_str(),
                Connect(c, "beliefs", "", false).c_str(), Bind(c, "observations", "").c_str());
  }
  // Liveness: every node that watches peers reports their first sighting, recovery and restart.
  for (const auto& [name, n] : c.nodes) {
    nodes::Node* node = nullptr;
    if (name == "estimator") node = &estimator_node->node();
    if (name == "planner") node = &planner_node->node();
    if (name == "vehicle") node = &vehicle_node->node();
    if (name == "perception") node = &perception_node->node();
    for (const std::string& w : n.watch)
      node->WatchPeers(w, [who = name](const std::string& peer, nodes::PeerEvent e) {
        std::printf("%s: peer %s %s\n", who.c_str(), peer.c_str(), nodes::ToString(e));
        std::fflush(stdout);
      });
  }
  std::printf("palletdock serve: running (Ctrl-C or SIGTERM to stop)\n");
  std::fflush(stdout);

  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  const auto start = std::chrono::steady_clock::now();
  v1::Decision last_decision = v1::DECISION_UNSPECIFIED;
  bool reported = false;
  while (g_signal.load() == 0) {
    try {
      for (nodes::Node* n : spun) {
        if (planner_node && n == &planner_node->node()) planner_node->SpinOnce(std::chrono::milliseconds(1));
        else n->SpinOnce(std::chrono::milliseconds(1));
      }
    } catch (const zmq::error_t& e) {
      if (e.num() != EINTR) throw;  // a signal interrupted a wait: the loop condition decides
    }
    if (planner_node && planner_node->last_command().decision() != last_decision) {
      // The planner's command changed: say so (a stop says why).
      const v1::PostureCommand& cmd = planner_node->last_command();
      last_decision = cmd.decision();
      std::printf("planner: %s (belief %llu): %s\n", v1::Decision_Name(cmd.decision()).c_str(),
                  static_cast<unsigned long long>(cmd.belief_sequence()), cmd.reason().c_str());
      std::fflush(stdout);
    }
    if (vehicle_node && vehicle_node->docking().over && !reported) {
      const auto& d = vehicle_node->docking();
      const bool inside = d.how == "docked" && sc.tolerance.Contains(d.final_error);
      std::printf("vehicle: %s; final error x %+.1f mm, y %+.1f mm, yaw %+.3f deg: %s\n", d.how.c_str(),
                  1e3 * d.final_error.x(), 1e3 * d.final_error.y(), d.final_error.z() * 180 / M_PI,
                  inside ? "inside the tolerance" : "not docked inside the tolerance");
      std::fflush(stdout);
      reported = true;
    }
    if (o.duration_s > 0.0 &&
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() > o.duration_s)
      break;
  }
  std::printf("palletdock serve: stopped%s\n",
              g_signal.load() != 0 ? (" by signal " + std::to_string(g_signal.load())).c_str() : " (duration over)");
  return 0;
}

const CommandRegistration kRegistration("serve", [](CLI::App& app, int* exit_code) {
  auto opts = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand("serve", "run palletdock nodes (vehicle, perception, estimator, planner) from a config");
  cmd->add_option("--config", opts->config, "JSON config (docs/protocol.md, \"Running the nodes\")")->required();
  cmd->add_option("--duration", opts->duration_s, "stop after this many seconds (0: until Ctrl-C or SIGTERM)")
      ->capture_default_str();
  cmd->callback([opts, exit_code] { *exit_code = Run(*opts); });
});

}  // namespace
}  // namespace palletdock::apps
