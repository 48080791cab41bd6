#include "toch/transports/log_safe.h"

#include <cstdint>

namespace toch::transports {
namespace {

constexpr std::string_view kEllipsis = "\xE2\x80\xA6";

// The length of the valid UTF-8 sequence that starts `text` at `i` (1 to 4), and its code point;
// 0 when the bytes there are not valid UTF-8 (a stray continuation byte, a truncated sequence, an
// overlong form, a surrogate or a code point beyond U+10FFFF).
std::size_t DecodeUtf8(std::string_view text, std::size_t i, char32_t& code_point) {
  const auto byte = [&text](std::size_t k) { return static_cast<std::uint8_t>(text[k]); };
  const std::uint8_t lead = byte(i);
  std::size_t length = 0;
  char32_t minimum = 0;
  if (lead < 0x80) {
    code_point = lead;
    return 1;
  } else if ((lead & 0xE0) == 0xC0) {
    length = 2;
    minimum = 0x80;
    code_point = lead & 0x1F;
  } else if ((lead & 0xF0) == 0xE0) {
    length = 3;
    minimum = 0x800;
    code_point = lead & 0x0F;
  } else if ((lead & 0xF8) == 0xF0) {
    length = 4;
    minimum = 0x10000;
    code_point = lead & 0x07;
  } else {
    return 0;
  }
  if (i + length > text.size()) return 0;
  for (std::size_t k = 1; k < length; ++k) {
    if ((byte(i + k) & 0xC0) != 0x80) return 0;
    code_point = (code_point << 6) | (byte(i + k) & 0x3F);
  }
  if (code_point < minimum || code_point > 0x10FFFF ||
      (code_point >= 0xD800 && code_point <= 0xDFFF)) {
    return 0;
  }
  return length;
}

bool IsUnsafe(char32_t c) {
  return c < 0x20 || (c >= 0x7F && c <= 0x9F) || c == 0x2028 || c == 0x2029 ||
         (c >= 0x202A && c <= 0x202E) || (c >= 0x2066 && c <= 0x2069);
}

void AppendHex(std::string& out, std::uint8_t byte) {
  constexpr std::string_view kDigits = "0123456789abcdef";
  out += "\\x";
  out += kDigits[byte >> 4];
  out += kDigits[byte & 0x0F];
}

}  // namespace

std::string LogSafe(std::string_view text, std::size_t max_bytes) {
  std::string out;
  std::string piece;
  for (std::size_t i = 0; i < text.size();) {
    piece.clear();
    char32_t code_point = 0;
    std::size_t length = DecodeUtf8(text, i, code_point);
    if (length == 0) {
      AppendHex(piece, static_cast<std::uint8_t>(text[i]));
      length = 1;
    } else if (code_point == '\n') {
      piece = "\\n";
    } else if (code_point == '\r') {
      piece = "\\r";
    } else if (code_point == '\t') {
      piece = "\\t";
    } else if (code_point == '\\') {
      piece = "\\\\";
    } else if (IsUnsafe(code_point)) {
      for (std::size_t k = 0; k < length; ++k) {
        AppendHex(piece, static_cast<std::uint8_t>(text[i + k]));
      }
    } else {
      piece = text.substr(i, length);
    }
    if (out.size() + piece.size() > max_bytes) {
      out += kEllipsis;
      return out;
    }
    out += piece;
    i += length;
  }
  return out;
}

}  // namespace toch::transports
