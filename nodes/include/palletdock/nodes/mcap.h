/// @file
/// Recording in MCAP (https://mcap.dev/spec, major version 0), the container that
/// Foxglove and the ROS 2 tools open. palletdock writes an unchunked file:
///
///     Magic Header Schema Channel... Message... DataEnd
///     [Summary: Schema Channel... Statistics] [Summary Offset...] Footer Magic
///
/// One protobuf schema, palletdock.v1.Envelope (encoding "protobuf", data = the
/// FileDescriptorSet of messages.proto), one channel per topic (message encoding
/// "protobuf"), and each Message record holds the Envelope bytes exactly as they
/// travelled, so a replay publishes the same bytes. Times are nanoseconds.
/// The data-section and summary CRC-32s are written and checked.
#pragma once

#include <cstdint>
#include <fstream>
#include <map>
#include <string>
#include <vector>

namespace palletdock::nodes {

/// CRC-32 (IEEE 802.3, reflected, as zlib) of `data`, continuing from `crc`.
std::uint32_t Crc32(const void* data, std::size_t size, std::uint32_t crc = 0);

class McapWriter {
 public:
  /// Opens `path` and writes the magic, the header and the Envelope schema.
  /// @throws std::runtime_error if the file cannot be written.
  explicit McapWriter(const std::string& path);
  ~McapWriter();
  McapWriter(const McapWriter&) = delete;
  McapWriter& operator=(const McapWriter&) = delete;

  /// Writes one message on `topic` (a channel is added on first use).
  void Write(const std::string& topic, std::uint64_t log_time_ns, std::uint64_t publish_time_ns,
             const std::string& envelope_bytes);

  /// Writes DataEnd, the summary and the footer; idempotent; called by the destructor.
  void Close();

  std::uint64_t messages() const { return message_count_; }

 private:
  void Record(std::uint8_t opcode, const std::string& body, bool data_section);

  std::ofstream out_;
  std::uint32_t data_crc_{0};
  std::uint64_t offset_{0};
  std::map<std::string, std::uint16_t> channels_{};
  std::map<std::uint16_t, std::uint64_t> channel_counts_{};
  std::map<std::uint16_t, std::uint32_t> channel_sequence_{};
  std::string schema_record_{};
  std::uint64_t message_count_{0};
  std::uint64_t first_time_ns_{0};
  std::uint64_t last_time_ns_{0};
  bool closed_{false};
};

struct McapMessage {
  std::string topic{};
  std::uint32_t sequence{0};
  std::uint64_t log_time_ns{0};
  std::uint64_t publish_time_ns{0};
  std::string data{};
};

struct McapChannel {
  std::uint16_t id{0};
  std::uint16_t schema_id{0};
  std::string topic{};
  std::string message_encoding{};
};

struct McapSchema {
  std::uint16_t id{0};
  std::string name{};
  std::string encoding{};
  std::string data{};
};

struct McapFile {
  std::string profile{};
  std::string library{};
  std::map<std::uint16_t, McapSchema> schemas{};
  std::map<std::uint16_t, McapChannel> channels{};
  std::vector<McapMessage> messages{};
  std::uint64_t summary_message_count{0};  ///< from the Statistics record
};

/// Reads a whole MCAP file (unchunked; chunked files are refused with a clear error).
/// @throws palletdock::ValidationError naming the byte offset if the file is malformed
/// or a CRC does not match.
McapFile ReadMcap(const std::string& path);

}  // namespace palletdock::nodes
