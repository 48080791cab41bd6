#include "toch/replay/capture.h"

#include <cerrno>
#include <cstring>
#include <msgpack.hpp>

#include "record_framing.h"

namespace toch::replay {
namespace {

using internal::kMaxRecordBytes;
using internal::RecordBytes;

constexpr char kMagic[8] = {'T', 'O', 'C', 'H', 'C', 'A', 'P', '\n'};
constexpr std::size_t kMagicSize = sizeof(kMagic);
constexpr std::uint8_t kKindMessage = 'M';
/// Longest topic accepted, bytes (the wire's topics are a few letters).
constexpr std::size_t kMaxTopicBytes = 256;

std::string EncodePayload(const CapturedMessage& message) {
  msgpack::sbuffer buffer;
  msgpack::packer<msgpack::sbuffer> pk(buffer);
  pk.pack_map(3);
  pk.pack(std::string("topic"));
  pk.pack(message.topic);
  pk.pack(std::string("recv_ns"));
  pk.pack(message.recv_ns);
  pk.pack(std::string("payload"));
  pk.pack_bin(static_cast<std::uint32_t>(message.payload.size()));
  pk.pack_bin_body(message.payload.data(), static_cast<std::uint32_t>(message.payload.size()));
  return std::string(buffer.data(), buffer.size());
}

/// Parses a message payload; `std::nullopt` with `why` set when it is not the documented map.
std::optional<CapturedMessage> DecodePayload(const std::string& bytes, std::string& why) {
  try {
    std::size_t offset = 0;
    const msgpack::unpack_limit limit(8, 8, 1u << 10, kMaxRecordBytes, 8, 2);
    const msgpack::object_handle handle =
        msgpack::unpack(bytes.data(), bytes.size(), offset, nullptr, nullptr, limit);
    if (offset != bytes.size()) {
      why = "trailing bytes after the message map";
      return std::nullopt;
    }
    const msgpack::object& map = handle.get();
    if (map.type != msgpack::type::MAP) {
      why = "the record is not a msgpack map";
      return std::nullopt;
    }
    CapturedMessage message;
    bool topic = false, recv = false, payload = false;
    for (std::uint32_t i = 0; i < map.via.map.size; ++i) {
      const msgpack::object_kv& kv = map.via.map.ptr[i];
      if (kv.key.type != msgpack::type::STR) continue;
      const std::string key = kv.key.as<std::string>();
      if (key == "topic" && kv.val.type == msgpack::type::STR) {
        message.topic = kv.val.as<std::string>();
        topic = message.topic.size() <= kMaxTopicBytes;
      } else if (key == "recv_ns" && (kv.val.type == msgpack::type::POSITIVE_INTEGER ||
                                      kv.val.type == msgpack::type::NEGATIVE_INTEGER)) {
        message.recv_ns = kv.val.as<std::int64_t>();
        recv = true;
      } else if (key == "payload" && kv.val.type == msgpack::type::BIN) {
        message.payload.assign(kv.val.via.bin.ptr, kv.val.via.bin.size);
        payload = true;
      }
    }
    if (!(topic && recv && payload)) {
      why =
          "the message map needs a str 'topic' (at most 256 bytes), an int 'recv_ns' and a bin "
          "'payload'";
      return std::nullopt;
    }
    return message;
  } catch (const std::exception& e) {
    why = std::string("the record is not valid msgpack (") + e.what() + ")";
    return std::nullopt;
  }
}

}  // namespace

CaptureWriter::CaptureWriter(const std::filesystem::path& path) : path_(path) {
  file_ = std::fopen(path.c_str(), "wb");
  if (file_ == nullptr) {
    throw CaptureError(path.string() + ": cannot create the capture (" + std::strerror(errno) +
                       ")");
  }
  if (std::fwrite(kMagic, 1, kMagicSize, file_) != kMagicSize || std::fflush(file_) != 0) {
    std::fclose(file_);
    throw CaptureError(path.string() + ": cannot write the capture's magic");
  }
}

CaptureWriter::~CaptureWriter() { std::fclose(file_); }

void CaptureWriter::Append(const CapturedMessage& message) {
  const std::string payload = EncodePayload(message);
  if (payload.size() > kMaxRecordBytes) {
    throw CaptureError(path_.string() + ": a " + std::to_string(message.payload.size()) +
                       "-byte message is larger than a record may be (16 MiB)");
  }
  const std::string record = RecordBytes(kKindMessage, payload);
  if (std::fwrite(record.data(), 1, record.size(), file_) != record.size() ||
      std::fflush(file_) != 0) {
    throw CaptureError(path_.string() + ": cannot append message " + std::to_string(num_messages_) +
                       " (" + std::strerror(errno) + ")");
  }
  ++num_messages_;
}

std::string EncodeCapture(const std::vector<CapturedMessage>& messages) {
  std::string out(kMagic, kMagicSize);
  for (const CapturedMessage& message : messages) {
    out += RecordBytes(kKindMessage, EncodePayload(message));
  }
  return out;
}

Capture DecodeCapture(const std::string& bytes, const std::string& origin) {
  if (bytes.size() < kMagicSize || bytes.compare(0, kMagicSize, kMagic, kMagicSize) != 0) {
    throw CaptureError(origin + ": not a capture (it does not start with \"TOCHCAP\\n\")");
  }
  Capture capture;
  std::size_t offset = kMagicSize;
  for (std::int64_t index = 0; offset < bytes.size(); ++index) {
    const std::string where =
        origin + ": record " + std::to_string(index) + " at byte " + std::to_string(offset);
    internal::RecordFault fault;
    std::string why;
    std::optional<internal::Record> read = internal::ReadRecord(bytes, offset, fault, why);
    if (!read && fault == internal::RecordFault::kCut) {
      capture.truncated = where + ": " + why;  // a recorder cut off mid-record
      break;
    }
    if (!read) throw CaptureError(where + ": " + why);
    offset = read->next_offset;
    if (read->kind != kKindMessage) continue;  // a later version's record
    std::optional<CapturedMessage> message = DecodePayload(read->payload, why);
    if (!message) throw CaptureError(where + ": " + why);
    capture.messages.push_back(std::move(*message));
  }
  return capture;
}

Capture ReadCapture(const std::filesystem::path& path) {
  std::string why;
  const std::optional<std::string> bytes = internal::ReadFileBytes(path, why);
  if (!bytes) throw CaptureError(path.string() + ": " + why);
  return DecodeCapture(*bytes, path.string());
}

}  // namespace toch::replay
