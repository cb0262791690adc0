// MCAP recording: every message kind written and read back byte for byte, the
// structure (magic, schema, channels, statistics) as the spec lays it out, and
// corruption found by the CRCs.
#include "palletdock/nodes/mcap.h"

#include <gtest/gtest.h>
#include <google/protobuf/descriptor.pb.h>

#include <filesystem>
#include <fstream>

#include "palletdock/proto/codec.h"
#include "test_support.h"

namespace palletdock::nodes {
namespace {
namespace v1 = palletdock::v1;

std::string TempPath(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("palletdock_" + name)).string();
}

TEST(Crc32, MatchesTheStandardCheckValue) {
  // The CRC-32/ISO-HDLC check value of "123456789".
  EXPECT_EQ(Crc32("123456789", 9), 0xCBF43926u);
  // Incremental equals one-shot.
  EXPECT_EQ(Crc32("6789", 4, Crc32("12345", 5)), 0xCBF43926u);
}

std::vector<std::pair<std::string, std::string>> EveryMessage() {
  std::vector<std::pair<std::string, std::string>> out;
  const Belief b = testing::ValidBelief(3, 2.0);
  out.emplace_back("belief", proto::EncodeEnvelope(proto::Wrap("belief", b)));
  Observation o;
  o.status = ObservationStatus::kNoPalletInView;
  o.message = "no stripe";
  out.emplace_back("observation", proto::EncodeEnvelope(proto::Wrap("observation", o)));
  proto::OdometryReading r;
  r.u = {0.2, 0.0, 0.0};
  out.emplace_back("odometry", proto::EncodeEnvelope(proto::Wrap("odometry", r)));
  v1::Frame f;
  f.set_encoding("mono8");
  f.set_width(2);
  f.set_height(2);
  f.set_data(std::string("\x00\x01\x02\x03", 4));
  out.emplace_back("frame", proto::EncodeEnvelope(proto::Wrap("frame", f)));
  out.emplace_back("plan_request", proto::EncodeEnvelope(proto::Wrap("plan_request", testing::ValidRequest(4))));
  v1::Plan p;
  p.set_decision(v1::DECISION_DOCK);
  p.set_request_id(4);
  out.emplace_back("plan", proto::EncodeEnvelope(proto::Wrap("plan", p)));
  v1::PostureCommand c;
  c.set_decision(v1::DECISION_STOP);
  out.emplace_back("posture_command", proto::EncodeEnvelope(proto::Wrap("posture_command", c)));
  v1::Heartbeat h;
  h.set_node("planner");
  out.emplace_back("heartbeat", proto::EncodeEnvelope(proto::Wrap("heartbeat", h)));
  return out;
}

TEST(Mcap, EveryMessageIsReadBackExactly) {
  const std::string path = TempPath("every.mcap");
  const auto messages = EveryMessage();
  {
    McapWriter w(path);
    std::uint64_t t = 1'000'000'000;
    for (int round = 0; round < 2; ++round)
      for (const auto& [topic, bytes] : messages) {
        t += 1000;
        w.Write(topic, t, t, bytes);
      }
    EXPECT_EQ(w.messages(), 2 * messages.size());
  }
  const McapFile f = ReadMcap(path);
  EXPECT_EQ(f.library, "palletdock");
  ASSERT_EQ(f.schemas.size(), 1u);
  const McapSchema& s = f.schemas.begin()->second;
  EXPECT_EQ(s.name, "palletdock.v1.Envelope");
  EXPECT_EQ(s.encoding, "protobuf");
  google::protobuf::FileDescriptorSet set;
  ASSERT_TRUE(set.ParseFromString(s.data));
  ASSERT_EQ(set.file_size(), 1);
  EXPECT_EQ(set.file(0).package(), "palletdock.v1");
  EXPECT_EQ(f.channels.size(), messages.size());
  for (const auto& [id, ch] : f.channels) EXPECT_EQ(ch.message_encoding, "protobuf") << ch.topic;
  ASSERT_EQ(f.messages.size(), 2 * messages.size());
  EXPECT_EQ(f.summary_message_count, 2 * messages.size());
  for (std::size_t i = 0; i < f.messages.size(); ++i) {
    const auto& [topic, bytes] = messages[i % messages.size()];
    EXPECT_EQ(f.messages[i].topic, topic);
    EXPECT_EQ(f.messages[i].data, bytes) << topic;
    EXPECT_EQ(f.messages[i].sequence, i / messages.size()) << "per-channel sequence";
    EXPECT_EQ(f.messages[i].log_time_ns, 1'000'000'000u + 1000 * (i + 1));
    // What was recorded decodes and validates as it did on the wire.
    EXPECT_EQ(proto::CheckUntrustedBytes(f.messages[i].data), v1::ERROR_CODE_OK) << topic;
  }
  std::filesystem::remove(path);
}

TEST(Mcap, CorruptedDataIsFoundByTheCrc) {
  const std::string path = TempPath("corrupt.mcap");
  {
    McapWriter w(path);
    w.Write("belief", 1, 1, proto::EncodeEnvelope(proto::Wrap("belief", testing::ValidBelief())));
  }
  std::string bytes;
  {
    std::ifstream in(path, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  const std::size_t at = bytes.find("R-M-L");
  ASSERT_NE(at, std::string::npos);
  bytes[at] = 'X';
  std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
  try {
    ReadMcap(path);
    FAIL() << "corruption not found";
  } catch (const ValidationError& e) {
    EXPECT_NE(std::string(e.what()).find("data section CRC"), std::string::npos) << e.what();
  }
  std::ofstream(path, std::ios::binary | std::ios::trunc) << "not an mcap file at all, long enough to be read";
  EXPECT_THROW(ReadMcap(path), ValidationError);
  std::filesystem::remove(path);
}

TEST(Mcap, AnEmptyRecordingIsValid) {
  const std::string path = TempPath("empty.mcap");
  { McapWriter w(path); }
  const McapFile f = ReadMcap(path);
  EXPECT_TRUE(f.messages.empty());
  EXPECT_EQ(f.summary_message_count, 0u);
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace palletdock::nodes
