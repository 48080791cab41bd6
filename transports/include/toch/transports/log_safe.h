#pragma once

/// Text from the wire made safe for a log line.
///
/// Strings a peer sends (an object id, a stream id) are untrusted: a newline would forge a log
/// line, an ESC sequence would drive the reader's terminal, and a long one would flood the log.
/// `LogSafe` returns a copy that is printable, valid UTF-8 and bounded:
///
/// - `\n`, `\r`, `\t` and `\\` (a backslash) are written as those two-character escapes;
/// - every other byte of a control character (U+0000 to U+001F, U+007F, the C1 controls U+0080 to
///   U+009F), of a line or paragraph separator (U+2028, U+2029) or of a bidirectional override
///   (U+202A to U+202E, U+2066 to U+2069), and every byte that is not part of valid UTF-8
///   (overlong forms and surrogates included), is written as `\xNN` (two lower-case hex digits);
/// - other characters, ASCII or not, are kept as they are;
/// - when the escaped text would exceed `max_bytes`, it is cut at a character or escape boundary
///   at or before `max_bytes` and `…` (U+2026) is appended.
///
/// The result is therefore at most `max_bytes + 3` bytes long. The escaping is unambiguous: a
/// backslash in the result always starts an escape. It does not quote: callers that need to show
/// where the text begins and ends put it between quotes themselves.

#include <cstddef>
#include <string>
#include <string_view>

namespace toch::transports {

/// The cap `LogSafe` applies by default, in bytes of escaped text: room for any id the protocol
/// carries.
inline constexpr std::size_t kLogSafeMaxBytes = 80;

/// `text` escaped and capped as described above. Never throws except `std::bad_alloc`.
std::string LogSafe(std::string_view text, std::size_t max_bytes = kLogSafeMaxBytes);

}  // namespace toch::transports
