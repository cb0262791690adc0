#include "palletdock/nodes/mcap.h"

#include <google/protobuf/descriptor.pb.h>

#include <array>
#include <cstring>
#include <iterator>
#include <stdexcept>

#include "palletdock/model/gaussian.h"
#include "palletdock/v1/messages.pb.h"

namespace palletdock::nodes {

namespace {
constexpr std::array<char, 8> kMagic{'\x89', 'M', 'C', 'A', 'P', '0', '\r', '\n'};
enum Op : std::uint8_t {
  kHeader = 0x01,
  kFooter = 0x02,
  kSchema = 0x03,
  kChannel = 0x04,
  kMessage = 0x05,
  kChunk = 0x06,
  kStatistics = 0x0B,
  kSummaryOffset = 0x0E,
  kDataEnd = 0x0F,
};

std::array<std::uint32_t, 256> MakeCrcTable() {
  std::array<std::uint32_t, 256> t{};
  for (std::uint32_t i = 0; i < 256; ++i) {
    std::uint32_t c = i;
    for (int k = 0; k < 8; ++k) c = (c & 1u) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
    t[i] = c;
  }
  return t;
}

// Little-endian builders.
void U8(std::string& s, std::uint8_t v) { s.push_back(static_cast<char>(v)); }
template <class T>
void Le(std::string& s, T v) {
  for (std::size_t i = 0; i < sizeof(T); ++i) s.push_back(static_cast<char>((static_cast<std::uint64_t>(v) >> (8 * i)) & 0xFF));
}
void Str(std::string& s, const std::string& v) {
  Le<std::uint32_t>(s, static_cast<std::uint32_t>(v.size()));
  s += v;
}

std::string EnvelopeDescriptorSet() {
  google::protobuf::FileDescriptorSet set;
  palletdock::v1::Envelope::descriptor()->file()->CopyTo(set.add_file());
  return set.SerializeAsString();
}

class Cursor {
 public:
  Cursor(const std::string& data, std::size_t begin, std::size_t end, std::size_t base)
      : d_(data), pos_(begin), end_(end), base_(base) {}
  template <class T>
  T Le() {
    Need(sizeof(T));
    std::uint64_t v = 0;
    for (std::size_t i = 0; i < sizeof(T); ++i) v |= std::uint64_t{static_cast<unsigned char>(d_[pos_ + i])} << (8 * i);
    pos_ += sizeof(T);
    return static_cast<T>(v);
  }
  std::string Bytes(std::size_t n) {
    Need(n);
    std::string s = d_.substr(pos_, n);
    pos_ += n;
    return s;
  }
  std::string Str() { return Bytes(Le<std::uint32_t>()); }
  std::string Rest() { return Bytes(end_ - pos_); }
  std::size_t pos() const { return pos_; }

 private:
  void Need(std::size_t n) const {
    if (n > end_ - pos_)
      throw ValidationError("mcap@" + std::to_string(base_ + pos_), "record truncated: need " + std::to_string(n) +
                                                                      " bytes, " + std::to_string(end_ - pos_) + " left");
  }
  const std::string& d_;
  std::size_t pos_, end_, base_;
};
}  // namespace

std::uint32_t Crc32(const void* data, std::size_t size, std::uint32_t crc) {
  static const std::array<std::uint32_t, 256> table = MakeCrcTable();
  const auto* p = static_cast<const unsigned char*>(data);
  crc = ~crc;
  for (std::size_t i = 0; i < size; ++i) crc = table[(crc ^ p[i]) & 0xFFu] ^ (crc >> 8);
  return ~crc;
}

McapWriter::McapWriter(const std::string& path) : out_(path, std::ios::binary | std::ios::trunc) {
  if (!out_) throw std::runtime_error("cannot write " + path);
  out_.write(kMagic.data(), kMagic.size());
  data_crc_ = Crc32(kMagic.data(), kMagic.size(), 0);
  offset_ = kMagic.size();
  std::string header;
  Str(header, "");  // no registered profile: plain protobuf messages
  Str(header, "palletdock");
  Record(kHeader, header, true);
  std::string schema;
  Le<std::uint16_t>(schema, 1);
  Str(schema, palletdock::v1::Envelope::descriptor()->full_name());
  Str(schema, "protobuf");
  Str(schema, EnvelopeDescriptorSet());
  schema_record_ = schema;
  Record(kSchema, schema, true);
}

McapWriter::~McapWriter() {
  try {
    Close();
  } catch (...) {
    // A destructor does not throw; Close() called explicitly reports the error.
  }
}

void McapWriter::Record(std::uint8_t opcode, const std::string& body, bool data_section) {
  std::string head;
  U8(head, opcode);
  Le<std::uint64_t>(head, body.size());
  out_.write(head.data(), static_cast<std::streamsize>(head.size()));
  out_.write(body.data(), static_cast<std::streamsize>(body.size()));
  if (data_section) {
    data_crc_ = Crc32(head.data(), head.size(), data_crc_);
    data_crc_ = Crc32(body.data(), body.size(), data_crc_);
  }
  offset_ += head.size() + body.size();
}

void McapWriter::Write(const std::string& topic, std::uint64_t log_time_ns, std::uint64_t publish_time_ns,
                       const std::string& bytes) {
  if (closed_) throw std::runtime_error("McapWriter: write after Close()");
  auto it = channels_.find(topic);
  if (it == channels_.end()) {
    const auto id = static_cast<std::uint16_t>(channels_.size() + 1);
    it = channels_.emplace(topic, id).first;
    std::string ch;
    Le<std::uint16_t>(ch, id);
    Le<std::uint16_t>(ch, 1);
    Str(ch, topic);
    Str(ch, "protobuf");
    Le<std::uint32_t>(ch, 0);  // empty metadata map
    Record(kChannel, ch, true);
  }
  std::string m;
  Le<std::uint16_t>(m, it->second);
  Le<std::uint32_t>(m, channel_sequence_[it->second]++);
  Le<std::uint64_t>(m, log_time_ns);
  Le<std::uint64_t>(m, publish_time_ns);
  m += bytes;
  Record(kMessage, m, true);
  ++channel_counts_[it->second];
  if (message_count_ == 0 || log_time_ns < first_time_ns_) first_time_ns_ = log_time_ns;
  if (message_count_ == 0 || log_time_ns > last_time_ns_) last_time_ns_ = log_time_ns;
  ++message_count_;
}

void McapWriter::Close() {
  if (closed_) return;
  closed_ = true;
  std::string end;
  Le<std::uint32_t>(end, data_crc_);
  Record(kDataEnd, end, false);

  // Summary: the schema, the channels, the statistics; with CRC over the summary,
  // the summary offsets and the footer up to its CRC field.
  std::string summary;
  auto add = [&summary](std::uint8_t op, const std::string& body) {
    U8(summary, op);
    Le<std::uint64_t>(summary, body.size());
    summary += body;
  };
  const std::uint64_t summary_start = offset_;
  add(kSchema, schema_record_);
  const std::uint64_t channel_group_start = summary_start + summary.size();
  for (const auto& [topic, id] : channels_) {
    std::string ch;
    Le<std::uint16_t>(ch, id);
    Le<std::uint16_t>(ch, 1);
    Str(ch, topic);
    Str(ch, "protobuf");
    Le<std::uint32_t>(ch, 0);
    add(kChannel, ch);
  }
  const std::uint64_t stats_start = summary_start + summary.size();
  std::string st;
  Le<std::uint64_t>(st, message_count_);
  Le<std::uint16_t>(st, 1);                                          // schemas
  Le<std::uint32_t>(st, static_cast<std::uint32_t>(channels_.size()));  // channels
  Le<std::uint32_t>(st, 0);                                          // attachments
  Le<std::uint32_t>(st, 0);                                          // metadata
  Le<std::uint32_t>(st, 0);                                          // chunks
  Le<std::uint64_t>(st, first_time_ns_);
  Le<std::uint64_t>(st, last_time_ns_);
  Le<std::uint32_t>(st, static_cast<std::uint32_t>(channel_counts_.size() * 10));
  for (const auto& [id, n] : channel_counts_) {
    Le<std::uint16_t>(st, id);
    Le<std::uint64_t>(st, n);
  }
  add(kStatistics, st);
  const std::uint64_t summary_offset_start = summary_start + summary.size();
  auto offset_record = [&](std::uint8_t op, std::uint64_t start, std::uint64_t length) {
    std::string so;
    U8(so, op);
    Le<std::uint64_t>(so, start);
    Le<std::uint64_t>(so, length);
    add(kSummaryOffset, so);
  };
  offset_record(kSchema, summary_start, channel_group_start - summary_start);
  if (!channels_.empty()) offset_record(kChannel, channel_group_start, stats_start - channel_group_start);
  offset_record(kStatistics, stats_start, summary_offset_start - stats_start);
  std::string footer_head;
  U8(footer_head, kFooter);
  Le<std::uint64_t>(footer_head, 8 + 8 + 4);
  Le<std::uint64_t>(footer_head, summary_start);
  Le<std::uint64_t>(footer_head, summary_offset_start);
  std::uint32_t crc = Crc32(summary.data(), summary.size(), 0);
  crc = Crc32(footer_head.data(), footer_head.size(), crc);
  Le<std::uint32_t>(footer_head, crc);
  out_.write(summary.data(), static_cast<std::streamsize>(summary.size()));
  out_.write(footer_head.data(), static_cast<std::streamsize>(footer_head.size()));
  out_.write(kMagic.data(), kMagic.size());
  out_.flush();
  if (!out_) throw std::runtime_error("McapWriter: write failed");
}

McapFile ReadMcap(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ValidationError(path, "cannot open");
  const std::string d((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::size_t min_size = 2 * kMagic.size() + 1 + 8 + 20;
  if (d.size() < min_size || std::memcmp(d.data(), kMagic.data(), kMagic.size()) != 0 ||
      std::memcmp(d.data() + d.size() - kMagic.size(), kMagic.data(), kMagic.size()) != 0)
    throw ValidationError(path, "not an MCAP file (magic bytes missing, " + std::to_string(d.size()) + " bytes)");
  McapFile f;
  std::size_t pos = kMagic.size();
  bool data_end = false;
  const std::size_t footer_pos = d.size() - kMagic.size() - (1 + 8 + 20);
  while (pos < footer_pos && !data_end) {
    Cursor head(d, pos, d.size(), 0);
    const auto op = head.Le<std::uint8_t>();
    const auto len = head.Le<std::uint64_t>();
    const std::size_t body = head.pos();
    if (len > d.size() - body)
      throw ValidationError("mcap@" + std::to_string(pos), "record length " + std::to_string(len) + " past the end");
    Cursor c(d, body, body + len, 0);
    switch (op) {
      case kHeader:
        f.profile = c.Str();
        f.library = c.Str();
        break;
      case kSchema: {
        McapSchema s;
        s.id = c.Le<std::uint16_t>();
        s.name = c.Str();
        s.encoding = c.Str();
        s.data = c.Str();
        f.schemas[s.id] = s;
        break;
      }
      case kChannel: {
        McapChannel ch;
        ch.id = c.Le<std::uint16_t>();
        ch.schema_id = c.Le<std::uint16_t>();
        ch.topic = c.Str();
        ch.message_encoding = c.Str();
        f.channels[ch.id] = ch;
        break;
      }
      case kMessage: {
        McapMessage m;
        const auto channel = c.Le<std::uint16_t>();
        const auto it = f.channels.find(channel);
        if (it == f.channels.end())
          throw ValidationError("mcap@" + std::to_string(pos), "message on unknown channel " + std::to_string(channel));
        m.topic = it->second.topic;
        m.sequence = c.Le<std::uint32_t>();
        m.log_time_ns = c.Le<std::uint64_t>();
        m.publish_time_ns = c.Le<std::uint64_t>();
        m.data = c.Rest();
        f.messages.push_back(std::move(m));
        break;
      }
      case kChunk:
        throw ValidationError("mcap@" + std::to_string(pos), "chunked MCAP files are not supported by this reader");
      case kDataEnd: {
        const auto crc = c.Le<std::uint32_t>();
        const std::uint32_t actual = Crc32(d.data(), pos, 0);
        if (crc != 0 && crc != actual)
          throw ValidationError("mcap@" + std::to_string(pos), "data section CRC " + std::to_string(crc) +
                                                                   " but the bytes give " + std::to_string(actual));
        data_end = true;
        break;
      }
      default: break;  // records this reader does not need are skipped, as the spec allows
    }
    pos = body + len;
  }
  if (!data_end) throw ValidationError(path, "no DataEnd record");
  Cursor footer(d, footer_pos, d.size() - kMagic.size(), 0);
  if (footer.Le<std::uint8_t>() != kFooter || footer.Le<std::uint64_t>() != 20)
    throw ValidationError("mcap@" + std::to_string(footer_pos), "no Footer record before the trailing magic");
  const auto summary_start = footer.Le<std::uint64_t>();
  footer.Le<std::uint64_t>();
  const auto summary_crc = footer.Le<std::uint32_t>();
  if (summary_start != 0) {
    if (summary_start > footer_pos)
      throw ValidationError("mcap.footer.summary_start", std::to_string(summary_start) + " past the footer");
    const std::uint32_t actual = Crc32(d.data() + summary_start, footer_pos + 1 + 8 + 16 - summary_start, 0);
    if (summary_crc != 0 && summary_crc != actual)
      throw ValidationError("mcap.footer.summary_crc", std::to_string(summary_crc) + " but the bytes give " +
                                                           std::to_string(actual));
    for (std::size_t p = summary_start; p < footer_pos;) {
      Cursor head(d, p, footer_pos, 0);
      const auto op = head.Le<std::uint8_t>();
      const auto len = head.Le<std::uint64_t>();
      if (len > footer_pos - head.pos())
        throw ValidationError("mcap@" + std::to_string(p), "summary record past the footer");
      if (op == kStatistics) {
        Cursor c(d, head.pos(), head.pos() + len, 0);
        f.summary_message_count = c.Le<std::uint64_t>();
      }
      p = head.pos() + len;
    }
  }
  return f;
}

}  // namespace palletdock::nodes
