// Recording and replay over tcp on 127.0.0.1: what a Recorder writes is exactly what
// was published, invalid messages are not recorded, and a replay delivers the same
// bytes to a subscriber.
#include "palletdock/nodes/recording.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <limits>

#include "test_support.h"

namespace palletdock::nodes {
namespace {
namespace v1 = palletdock::v1;
using namespace std::chrono_literals;
using testing::Eventually;

TEST(Recording, RecordsExactlyThePublishedBytesAndReplaysThem) {
  zmq::context_t ctx;
  const SecurityConfig off{.curve = false};
  const std::string path = (std::filesystem::temp_directory_path() / "palletdock_recording_test.mcap").string();
  StreamPublisher observations(ctx, streams::Observations(), "tcp://127.0.0.1:*", true, off);
  StreamPublisher odometry(ctx, streams::Odometry(), "tcp://127.0.0.1:*", true, off);
  Recorder recorder(ctx, {{streams::Observations(), observations.endpoint()}, {streams::Odometry(), odometry.endpoint()}},
                    off, path);
  // Slow joiner: probe until both subscriptions are live.
  v1::Observation probe;
  probe.set_status(v1::OBSERVATION_STATUS_NO_PALLET_IN_VIEW);
  proto::OdometryReading r;
  r.time_s = 1.0;
  ASSERT_TRUE(Eventually(100, [&] {
    observations.Publish(probe);
    odometry.Publish(r);
    recorder.RecordFor(10ms);
    const auto st = recorder.inbound_stats();
    return st[0].accepted > 0 && st[1].accepted > 0;
  }));
  const std::uint64_t before = recorder.messages();
  std::vector<std::string> published;
  for (int i = 1; i <= 5; ++i) {
    v1::Observation o = probe;
    o.set_sequence(static_cast<std::uint64_t>(i));
    o.set_time_s(2.0 + i);
    observations.Publish(o);
    published.push_back(proto::EncodeEnvelope(proto::Wrap("observation", o)));
    v1::Observation bad = o;
    bad.set_processing_time_s(std::numeric_limits<double>::infinity());
    observations.Publish(bad);  // rejected: never recorded
  }
  ASSERT_TRUE(Eventually(100, [&] {
    recorder.RecordFor(10ms);
    return recorder.messages() - before == 5;
  }));
  recorder.RecordFor(20ms);
  EXPECT_EQ(recorder.messages() - before, 5u);
  EXPECT_EQ(recorder.inbound_stats()[0].rejected, 5u);
  recorder.Close();

  const McapFile file = ReadMcap(path);
  std::vector<std::string> recorded;
  for (const McapMessage& m : file.messages)
    if (m.topic == "observation" && proto::DecodeEnvelope(m.data).observation().sequence() > 0) recorded.push_back(m.data);
  EXPECT_EQ(recorded, published);

  // Replay the observations to a fresh subscriber, as fast as possible.
  StreamPublisher replay_pub(ctx, streams::Observations(), "tcp://127.0.0.1:*", true, off);
  StreamSubscriber sub(ctx, streams::Observations(), replay_pub.endpoint(), false, off);
  ASSERT_TRUE(Eventually(100, [&] {
    replay_pub.Publish(probe);
    return sub.Receive(10ms).has_value();
  }));
  while (sub.Receive(20ms)) {
  }
  McapFile only_numbered = file;
  std::erase_if(only_numbered.messages, [](const McapMessage& m) {
    return m.topic != "observation" || proto::DecodeEnvelope(m.data).observation().sequence() == 0;
  });
  EXPECT_EQ(Replay(only_numbered, {{"observation", &replay_pub}}, 0.0), 5u);
  std::vector<std::string> replayed;
  ASSERT_TRUE(Eventually(100, [&] {
    std::string raw;
    if (sub.Receive(10ms, {}, &raw)) replayed.push_back(raw);
    return replayed.size() == 5;
  }));
  EXPECT_EQ(replayed, published);
  std::filesystem::remove(path);
}

TEST(Recording, UnknownTopicIsNamed) {
  try {
    streams::ByTopic("velocity");
    FAIL();
  } catch (const ValidationError& e) {
    EXPECT_EQ(e.field(), "topic");
    EXPECT_NE(std::string(e.what()).find("\"velocity\""), std::string::npos);
  }
}

}  // namespace
}  // namespace palletdock::nodes
