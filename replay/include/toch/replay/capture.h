#pragma once

/// The `.tochcap` capture format: the wire messages one subscriber received, in order, each with
/// its topic and its time of receipt. `toch record` writes it from any live stream (a tracker's
/// `frame`s, the refiner's `refined` and `stats`, in-band `object`s); `toch replay` plays it.
///
/// On disk (docs/RECORDING.md) it is the 8-byte magic `TOCHCAP\n` and then one record per
/// message, framed as the `.tochrec` records are (`[u32 length][u8 kind 'M'][u32 crc32][payload]`,
/// little-endian), the payload a msgpack map `{"topic": str, "recv_ns": int64, "payload": bin}`.
/// The writer flushes every record, so a capture cut off mid-write (the recorder killed, the disk
/// full) keeps every record before the cut, and the reader reports where the cut was.

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace toch::replay {

/// The file name extension of captures, with its dot.
inline constexpr char kCaptureExtension[] = ".tochcap";

/// A capture that cannot be read or written. The message names the file and, for a bad record,
/// its 0-based index and byte offset.
class CaptureError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// One received message.
struct CapturedMessage {
  /// The ZeroMQ topic frame, as received.
  std::string topic;
  /// When it was received, nanoseconds on the recorder's system clock (since the Unix epoch).
  std::int64_t recv_ns = 0;
  /// The payload frame, as received (a msgpack map for the wire's topics).
  std::string payload;

  friend bool operator==(const CapturedMessage& a, const CapturedMessage& b) {
    return a.topic == b.topic && a.recv_ns == b.recv_ns && a.payload == b.payload;
  }
};

/// Appends messages to a new capture file, one flushed record each.
class CaptureWriter {
 public:
  /// Creates (or truncates) `path` and writes the magic. Throws `CaptureError` when it cannot.
  explicit CaptureWriter(const std::filesystem::path& path);
  ~CaptureWriter();
  CaptureWriter(const CaptureWriter&) = delete;
  CaptureWriter& operator=(const CaptureWriter&) = delete;

  /// Appends one message and flushes it to the operating system. Throws `CaptureError` when the
  /// write fails or the message is larger than a record may be (16 MiB).
  void Append(const CapturedMessage& message);

  std::int64_t num_messages() const { return num_messages_; }

 private:
  std::filesystem::path path_;
  std::FILE* file_ = nullptr;
  std::int64_t num_messages_ = 0;
};

/// What a capture file holds.
struct Capture {
  std::vector<CapturedMessage> messages;
  /// Set when the file ends inside a record (a recorder cut off mid-write): where, and what was
  /// cut. Every record before it is in `messages`.
  std::optional<std::string> truncated;
};

/// Encodes and decodes a whole capture in memory (`origin` names it in errors).
std::string EncodeCapture(const std::vector<CapturedMessage>& messages);
Capture DecodeCapture(const std::string& bytes, const std::string& origin);

/// Reads a capture. A file cut inside its last record is read up to the cut (`truncated`).
/// Throws `CaptureError` for a missing file, a bad magic, and a complete record that is corrupt
/// (CRC mismatch, a payload that is not the map above), naming the record and its offset.
Capture ReadCapture(const std::filesystem::path& path);

}  // namespace toch::replay
