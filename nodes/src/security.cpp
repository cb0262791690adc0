#include "palletdock/nodes/security.h"

#include <sys/stat.h>

#include <array>
#include <cstdio>
#include <fstream>
#include <zmq_addon.hpp>
#include <stdexcept>

#include "palletdock/model/gaussian.h"

namespace palletdock::nodes {

CurveKeyPair CurveKeyPair::Generate() {
  std::array<char, 41> pub{}, sec{};
  if (zmq_curve_keypair(pub.data(), sec.data()) != 0)
    throw std::runtime_error("zmq_curve_keypair failed: libzmq built without CURVE");
  return {pub.data(), sec.data()};
}

void ValidateZ85Key(const std::string& z85, const std::string& field) {
  if (z85.size() != 40)
    throw ValidationError(field, "a Z85 key has 40 characters, got " + std::to_string(z85.size()));
  std::array<std::uint8_t, 32> bin{};
  if (zmq_z85_decode(bin.data(), z85.c_str()) == nullptr)
    throw ValidationError(field, "not Z85 (\"" + z85 + "\")");
}

std::string PublicKeyOf(const std::string& secret_z85, const std::string& field) {
  ValidateZ85Key(secret_z85, field);
  std::array<char, 41> pub{};
  if (zmq_curve_public(pub.data(), secret_z85.c_str()) != 0)
    throw ValidationError(field, "zmq_curve_public refused the key");
  return pub.data();
}

namespace {
void WriteFile(const std::string& path, const std::string& text, mode_t mode) {
  // Create with the final mode so that the secret is never readable by others.
  std::FILE* f = nullptr;
  {
    const mode_t old = umask(0077 & ~mode);
    f = std::fopen(path.c_str(), "w");
    umask(old);
  }
  if (f == nullptr) throw std::runtime_error("cannot write " + path);
  const bool ok = std::fputs(text.c_str(), f) >= 0;
  if (std::fclose(f) != 0 || !ok) throw std::runtime_error("cannot write " + path);
  if (chmod(path.c_str(), mode) != 0) throw std::runtime_error("cannot chmod " + path);
}
}  // namespace

void WriteKeyPair(const CurveKeyPair& pair, const std::string& prefix) {
  ValidateZ85Key(pair.secret_z85, "secret_key");
  ValidateZ85Key(pair.public_z85, "public_key");
  WriteFile(prefix + ".key", "# palletdock CURVE secret key (Z85); keep private\n" + pair.secret_z85 + "\n", 0600);
  WriteFile(prefix + ".pub", "# palletdock CURVE public key (Z85)\n" + pair.public_z85 + "\n", 0644);
}

std::string ReadKeyFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw ValidationError(path, "cannot open key file");
  std::string line;
  while (std::getline(in, line)) {
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
    if (line.empty() || line.front() == '#') continue;
    ValidateZ85Key(line, path);
    return line;
  }
  throw ValidationError(path, "no key in file");
}

CurveKeyPair LoadKeyPair(const std::string& prefix) {
  CurveKeyPair p;
  p.secret_z85 = ReadKeyFile(prefix + ".key");
  p.public_z85 = PublicKeyOf(p.secret_z85, prefix + ".key");
  return p;
}

void SecurityConfig::Validate() const {
  if (!curve) return;
  if (!own.secret_z85.empty()) ValidateZ85Key(own.secret_z85, "security.own.secret");
  if (!own.public_z85.empty()) ValidateZ85Key(own.public_z85, "security.own.public");
  if (!server_public_z85.empty()) ValidateZ85Key(server_public_z85, "security.server_public");
  for (std::size_t i = 0; i < admitted_clients_z85.size(); ++i)
    ValidateZ85Key(admitted_clients_z85[i], "security.admitted_clients[" + std::to_string(i) + "]");
}

bool NeedsSecurity(const std::string& endpoint) {
  return endpoint.rfind("tcp://", 0) == 0 || endpoint.rfind("ipc://", 0) == 0;
}

void ApplyServerSecurity(zmq::socket_t& s, const std::string& endpoint, const SecurityConfig& c) {
  if (!c.curve || !NeedsSecurity(endpoint)) return;
  ValidateZ85Key(c.own.secret_z85, "security.own.secret");
  s.set(zmq::sockopt::curve_server, 1);
  s.set(zmq::sockopt::curve_secretkey, c.own.secret_z85);
  // A non-empty domain makes every handshake go through ZAP.
  s.set(zmq::sockopt::zap_domain, "palletdock");
}

void ApplyClientSecurity(zmq::socket_t& s, const std::string& endpoint, const SecurityConfig& c) {
  if (!c.curve || !NeedsSecurity(endpoint)) return;
  ValidateZ85Key(c.server_public_z85, "security.server_public");
  ValidateZ85Key(c.own.secret_z85, "security.own.secret");
  s.set(zmq::sockopt::curve_serverkey, c.server_public_z85);
  s.set(zmq::sockopt::curve_publickey, c.own.public_z85.empty() ? PublicKeyOf(c.own.secret_z85) : c.own.public_z85);
  s.set(zmq::sockopt::curve_secretkey, c.own.secret_z85);
}

ZapHandler::ZapHandler(zmq::context_t& context, const std::vector<std::string>& admitted)
    : context_(context), socket_(context, zmq::socket_type::rep), stop_pull_(context, zmq::socket_type::pull) {
  for (std::size_t i = 0; i < admitted.size(); ++i) {
    ValidateZ85Key(admitted[i], "admitted_clients[" + std::to_string(i) + "]");
    std::array<std::uint8_t, 32> bin{};
    zmq_z85_decode(bin.data(), admitted[i].c_str());
    admitted_binary_.emplace(reinterpret_cast<const char*>(bin.data()), bin.size());
  }
  socket_.set(zmq::sockopt::linger, 0);
  socket_.bind("inproc://zeromq.zap.01");
  stop_endpoint_ = "inproc://palletdock.zap.stop." + std::to_string(reinterpret_cast<std::uintptr_t>(this));
  stop_pull_.set(zmq::sockopt::linger, 0);
  stop_pull_.bind(stop_endpoint_);
  thread_ = std::thread([this] { Run(); });
}

ZapHandler::~ZapHandler() {
  {
    zmq::socket_t push(context_, zmq::socket_type::push);
    push.set(zmq::sockopt::linger, 0);
    push.connect(stop_endpoint_);
    push.send(zmq::str_buffer("stop"), zmq::send_flags::none);
  }
  thread_.join();
}

void ZapHandler::Run() {
  // RFC 27: request = version, request id, domain, address, identity, mechanism, credentials...;
  // reply = version, request id, status code, status text, user id, metadata.
  std::array<zmq::pollitem_t, 2> items{{{socket_.handle(), 0, ZMQ_POLLIN, 0}, {stop_pull_.handle(), 0, ZMQ_POLLIN, 0}}};
  for (;;) {
    zmq::poll(items.data(), items.size(), std::chrono::milliseconds(-1));
    if (items[1].revents & ZMQ_POLLIN) return;
    if (!(items[0].revents & ZMQ_POLLIN)) continue;
    std::vector<zmq::message_t> req;
    if (!zmq::recv_multipart(socket_, std::back_inserter(req))) continue;
    ++requests_;
    std::string status = "400", text = "refused", user;
    if (req.size() >= 6 && req[0].to_string_view() == "1.0") {
      const std::string_view mechanism = req[5].to_string_view();
      if (mechanism == "CURVE" && req.size() >= 7 && req[6].size() == 32) {
        const std::string key(static_cast<const char*>(req[6].data()), 32);
        if (admitted_binary_.count(key) != 0) {
          std::array<char, 41> z85{};
          zmq_z85_encode(z85.data(), reinterpret_cast<const std::uint8_t*>(key.data()), 32);
          status = "200";
          text = "OK";
          user = z85.data();
        } else {
          text = "client key not admitted";
        }
      } else {
        text = "mechanism not admitted";
      }
    } else {
      text = "bad ZAP request";
    }
    if (status != "200") ++refused_;
    std::array<zmq::const_buffer, 6> reply{zmq::buffer(std::string_view("1.0")),
                                           zmq::buffer(req.size() > 1 ? req[1].to_string_view() : std::string_view()),
                                           zmq::buffer(status), zmq::buffer(text), zmq::buffer(user),
                                           zmq::const_buffer(nullptr, 0)};
    zmq::send_multipart(socket_, reply);
  }
}

}  // namespace palletdock::nodes
