/// @file
/// CURVE security for palletdock's tcp endpoints: key pairs in files (Z85 text, as
/// `palletdock keygen` writes them) and a ZAP handler (ZeroMQ RFC 27) that admits only
/// configured client public keys. inproc endpoints run without security (the peers
/// share a process); tcp endpoints are CURVE-encrypted unless the config turns it off.
#pragma once

#include <atomic>
#include <memory>
#include <set>
#include <string>
#include <thread>
#include <vector>
#include <zmq.hpp>

namespace palletdock::nodes {

/// A CURVE key pair as Z85 strings (40 characters each).
struct CurveKeyPair {
  std::string public_z85{};
  std::string secret_z85{};

  /// A fresh pair from libsodium via zmq_curve_keypair.
  static CurveKeyPair Generate();
};

/// The public key of a Z85 secret key (zmq_curve_public).
/// @throws palletdock::ValidationError naming `field` if the key is not 40 Z85 characters.
std::string PublicKeyOf(const std::string& secret_z85, const std::string& field = "secret_key");

/// @throws palletdock::ValidationError naming `field` if `z85` is not a 40-character Z85 key.
void ValidateZ85Key(const std::string& z85, const std::string& field);

/// Writes PREFIX.key (the secret key, mode 0600) and PREFIX.pub (the public key, 0644).
/// Each file holds one comment line starting with '#' and the key on its own line.
/// @throws std::runtime_error if a file cannot be written.
void WriteKeyPair(const CurveKeyPair& pair, const std::string& prefix);

/// Reads a key file written by WriteKeyPair: the first line that is not empty and does
/// not start with '#'. @throws palletdock::ValidationError naming the path if absent or not a key.
std::string ReadKeyFile(const std::string& path);

/// A key pair from PREFIX.key (the public key is derived from the secret).
CurveKeyPair LoadKeyPair(const std::string& prefix);

/// How a node secures its sockets. Applies to tcp:// endpoints only.
struct SecurityConfig {
  bool curve{true};                        ///< CURVE on tcp (default on)
  CurveKeyPair own{};                      ///< this node's key pair
  std::string server_public_z85{};         ///< for client-side sockets: the server's public key
  std::vector<std::string> admitted_clients_z85{};  ///< for server-side sockets: admitted client keys

  /// @throws palletdock::ValidationError if curve is on and a key is malformed.
  void Validate() const;
};

/// True for tcp:// (and ipc://) endpoints, which leave the process.
bool NeedsSecurity(const std::string& endpoint);

/// Sets the CURVE server options on `socket` if `endpoint` needs security and curve is
/// on. A ZapHandler must run in the socket's context before it binds.
void ApplyServerSecurity(zmq::socket_t& socket, const std::string& endpoint, const SecurityConfig& config);

/// Sets the CURVE client options on `socket` if `endpoint` needs security and curve is on.
void ApplyClientSecurity(zmq::socket_t& socket, const std::string& endpoint, const SecurityConfig& config);

/// A ZAP handler on inproc://zeromq.zap.01 in one context: admits a CURVE client whose
/// public key is in the admitted set (status 200, user id = the Z85 key) and refuses
/// every other request (status 400). One per context; it must outlive the context's
/// secured sockets and be started before they bind.
class ZapHandler {
 public:
  ZapHandler(zmq::context_t& context, const std::vector<std::string>& admitted_clients_z85);
  ~ZapHandler();
  ZapHandler(const ZapHandler&) = delete;
  ZapHandler& operator=(const ZapHandler&) = delete;

  /// Requests answered so far, and how many were refused.
  std::uint64_t requests() const { return requests_.load(); }
  std::uint64_t refused() const { return refused_.load(); }

 private:
  void Run();

  zmq::context_t& context_;
  std::set<std::string> admitted_binary_{};  ///< 32-byte keys
  zmq::socket_t socket_;
  zmq::socket_t stop_pull_;
  std::string stop_endpoint_{};
  std::atomic<std::uint64_t> requests_{0};
  std::atomic<std::uint64_t> refused_{0};
  std::thread thread_{};
};

}  // namespace palletdock::nodes
