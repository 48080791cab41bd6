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
