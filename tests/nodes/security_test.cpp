// CURVE with the ZAP handler over tcp on 127.0.0.1: an admitted client is served, a
// client with an unadmitted key or without CURVE is refused at the handshake, and the
// server goes on serving the admitted client. Key files as keygen writes them.
#include "palletdock/nodes/security.h"

#include <gtest/gtest.h>
#include <sys/stat.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <thread>

#include "palletdock/nodes/plan_service.h"
#include "test_support.h"

namespace palletdock::nodes {
namespace {
namespace v1 = palletdock::v1;
using namespace std::chrono_literals;

TEST(Security, KeyFilesRoundTripAndTheSecretIsPrivate) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / "palletdock_security_test";
  std::filesystem::create_directories(dir);
  const std::string prefix = (dir / "node").string();
  const CurveKeyPair pair = CurveKeyPair::Generate();
  WriteKeyPair(pair, prefix);
  struct stat st {};
  ASSERT_EQ(stat((prefix + ".key").c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u);
  const CurveKeyPair loaded = LoadKeyPair(prefix);
  EXPECT_EQ(loaded.secret_z85, pair.secret_z85);
  EXPECT_EQ(loaded.public_z85, pair.public_z85);
  EXPECT_EQ(ReadKeyFile(prefix + ".pub"), pair.public_z85);
  std::ofstream(prefix + ".bad") << "# comment\nnot-a-key\n";
  try {
    ReadKeyFile(prefix + ".bad");
    FAIL();
  } catch (const ValidationError& e) {
    EXPECT_EQ(e.field(), prefix + ".bad");
    EXPECT_NE(std::string(e.what()).find("40 characters, got 9"), std::string::npos) << e.what();
  }
  std::filesystem::remove_all(dir);
}

class SecuredServer {
 public:
  SecuredServer(zmq::context_t& ctx, const CurveKeyPair& server_keys, const std::vector<std::string>& admitted)
      : zap_(ctx, admitted),
        server_(ctx, "tcp://127.0.0.1:*", AcceptingHandler, {},
                SecurityConfig{.curve = true, .own = server_keys, .server_public_z85 = {}, .admitted_clients_z85 = admitted}),
        thread_([this] {
          while (!stop_) server_.ServeOnce(10ms);
        }) {}
  ~SecuredServer() {
    stop_ = true;
    thread_.join();
  }
  const std::string& endpoint() const { return server_.endpoint(); }
  const ZapHandler& zap() const { return zap_; }

 private:
  ZapHandler zap_;
  PlanServer server_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

SecurityConfig ClientSecurity(const CurveKeyPair& own, const CurveKeyPair& server) {
  return {.curve = true, .own = own, .server_public_z85 = server.public_z85, .admitted_clients_z85 = {}};
}

TEST(Security, OnlyAdmittedCurveClientsAreServed) {
  zmq::context_t ctx;
  const CurveKeyPair server_keys = CurveKeyPair::Generate();
  const CurveKeyPair admitted = CurveKeyPair::Generate();
  const CurveKeyPair stranger = CurveKeyPair::Generate();
  SecuredServer server(ctx, server_keys, {admitted.public_z85});

  PlanClient good(ctx, server.endpoint(), {.timeout = 500ms, .attempts = 1}, ClientSecurity(admitted, server_keys));
  PlanClient unknown(ctx, server.endpoint(), {.timeout = 150ms, .attempts = 1}, ClientSecurity(stranger, server_keys));
  PlanClient plain(ctx, server.endpoint(), {.timeout = 150ms, .attempts = 1}, SecurityConfig{.curve = false});

  std::optional<v1::Plan> ok = good.Request(testing::ValidRequest(1));
  ASSERT_TRUE(ok.has_value());
  EXPECT_EQ(ok->error_code(), v1::ERROR_CODE_OK);

  // Refused at the handshake: no reply ever comes.
  EXPECT_FALSE(unknown.Request(testing::ValidRequest(1)).has_value());
  EXPECT_FALSE(plain.Request(testing::ValidRequest(1)).has_value());
  EXPECT_GE(server.zap().refused(), 1u) << "the unadmitted key was refused by the ZAP handler";

  ok = good.Request(testing::ValidRequest(2));
  ASSERT_TRUE(ok.has_value());
  EXPECT_EQ(ok->request_id(), 2u);
}

TEST(Security, ClientWithTheWrongServerKeyIsNotServed) {
  zmq::context_t ctx;
  const CurveKeyPair server_keys = CurveKeyPair::Generate();
  const CurveKeyPair client_keys = CurveKeyPair::Generate();
  const CurveKeyPair impostor = CurveKeyPair::Generate();
  SecuredServer server(ctx, server_keys, {client_keys.public_z85});
  PlanClient fooled(ctx, server.endpoint(), {.timeout = 150ms, .attempts = 1}, ClientSecurity(client_keys, impostor));
  EXPECT_FALSE(fooled.Request(testing::ValidRequest(1)).has_value());
}

TEST(Security, InprocNeedsNoKeysAndTcpDoes) {
  EXPECT_FALSE(NeedsSecurity("inproc://belief"));
  EXPECT_TRUE(NeedsSecurity("tcp://127.0.0.1:5550"));
  zmq::context_t ctx;
  zmq::socket_t s(ctx, zmq::socket_type::pub);
  SecurityConfig no_keys;  // curve on by default
  EXPECT_NO_THROW(ApplyServerSecurity(s, "inproc://x", no_keys));
  EXPECT_THROW(ApplyServerSecurity(s, "tcp://127.0.0.1:*", no_keys), ValidationError);
}

}  // namespace
}  // namespace palletdock::nodes
