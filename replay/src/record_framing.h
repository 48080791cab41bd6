#pragma once

/// The framing shared by the project's record files (`.tochrec` recordings, `.tochcap`
/// captures): after an 8-byte magic, records of `[u32 length][u8 kind][u32 crc32][payload]`,
/// little-endian, the CRC-32 (IEEE, as zlib computes it) of the payload.

#include <array>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>

namespace toch::replay::internal {

/// `[u32 length][u8 kind][u32 crc32]` before each payload.
inline constexpr std::size_t kRecordPrefixSize = 9;
/// Longest payload a reader accepts, bytes.
inline constexpr std::uint32_t kMaxRecordBytes = 16u << 20;

/// CRC-32 (IEEE 802.3, reflected polynomial 0xEDB88320), as zlib computes it.
inline std::uint32_t Crc32(const char* data, std::size_t size) {
  static const std::array<std::uint32_t, 256> table = [] {
    std::array<std::uint32_t, 256> t{};
    for (std::uint32_t i = 0; i < 256; ++i) {
      std::uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1u) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
      t[i] = c;
    }
    return t;
  }();
  std::uint32_t crc = 0xFFFFFFFFu;
  for (std::size_t i = 0; i < size; ++i) {
    crc = table[(crc ^ static_cast<unsigned char>(data[i])) & 0xFFu] ^ (crc >> 8);
  }
  return crc ^ 0xFFFFFFFFu;
}

inline void PutU32(std::string& out, std::uint32_t value) {
  for (int i = 0; i < 4; ++i) out.push_back(static_cast<char>((value >> (8 * i)) & 0xFFu));
}

inline std::uint32_t GetU32(const char* p) {
  std::uint32_t value = 0;
  for (int i = 0; i < 4; ++i)
    value |= static_cast<std::uint32_t>(static_cast<unsigned char>(p[i])) << (8 * i);
  return value;
}

/// One record: its prefix and `payload`.
inline std::string RecordBytes(std::uint8_t kind, const std::string& payload) {
  std::string out;
  out.reserve(kRecordPrefixSize + payload.size());
  PutU32(out, static_cast<std::uint32_t>(payload.size()));
  out.push_back(static_cast<char>(kind));
  PutU32(out, Crc32(payload.data(), payload.size()));
  out += payload;
  return out;
}

/// One record read from a file's bytes.
struct Record {
  std::uint8_t kind = 0;
  std::string payload;
  /// Where the next record starts.
  std::size_t next_offset = 0;
};

/// What is wrong with the bytes at a record's offset.
enum class RecordFault {
  /// The file ends inside the record: a writer cut off mid-record.
  kCut,
  /// The record is complete but corrupt: an impossible length, or a CRC mismatch.
  kCorrupt,
};

/// Reads the record at `offset` (`offset < bytes.size()`), checking its length and CRC. On a
/// fault, returns `std::nullopt` and sets `fault` and `why` ("truncated record prefix", "CRC
/// mismatch (the record is corrupt)", ...).
inline std::optional<Record> ReadRecord(const std::string& bytes, std::size_t offset,
                                        RecordFault& fault, std::string& why) {
  const std::size_t left = bytes.size() - offset;
  if (left < kRecordPrefixSize) {
    fault = RecordFault::kCut;
    why = "truncated record prefix (" + std::to_string(left) + " of " +
          std::to_string(kRecordPrefixSize) + " bytes)";
    return std::nullopt;
  }
  const std::uint32_t length = GetU32(bytes.data() + offset);
  Record record;
  record.kind = static_cast<std::uint8_t>(bytes[offset + 4]);
  const std::uint32_t crc = GetU32(bytes.data() + offset + 5);
  if (length > kMaxRecordBytes) {
    fault = RecordFault::kCorrupt;
    why = "record length " + std::to_string(length) + " exceeds the limit of " +
          std::to_string(kMaxRecordBytes) + " bytes";
    return std::nullopt;
  }
  if (left - kRecordPrefixSize < length) {
    fault = RecordFault::kCut;
    why = "truncated (" + std::to_string(length) + " payload bytes announced, " +
          std::to_string(left - kRecordPrefixSize) + " left)";
    return std::nullopt;
  }
  record.payload = bytes.substr(offset + kRecordPrefixSize, length);
  record.next_offset = offset + kRecordPrefixSize + length;
  if (Crc32(record.payload.data(), record.payload.size()) != crc) {
    fault = RecordFault::kCorrupt;
    why = "CRC mismatch (the record is corrupt)";
    return std::nullopt;
  }
  return record;
}

/// The bytes of the file at `path`; `std::nullopt` with `why` set ("cannot open for reading",
/// "read failed") when it cannot be read.
inline std::optional<std::string> ReadFileBytes(const std::filesystem::path& path,
                                                std::string& why) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    why = "cannot open for reading";
    return std::nullopt;
  }
  std::ostringstream content;
  content << in.rdbuf();
  if (in.bad()) {
    why = "read failed";
    return std::nullopt;
  }
  return content.str();
}

}  // namespace toch::replay::internal
