// Tests of the security side of toch::transports: the classification of exposed endpoints, and
// log-safe text.

#include <gtest/gtest.h>

#include <string>

#include "toch/transports/endpoint_exposure.h"
#include "toch/transports/log_safe.h"

namespace toch::transports {
namespace {

// ---------------------------------------------------------------------------------------------
// Log-safe text.

TEST(LogSafe, KeepsPrintableTextAndValidUtf8) {
  EXPECT_EQ(LogSafe("mug_01"), "mug_01");
  EXPECT_EQ(LogSafe("tasse \xC3\xA0 caf\xC3\xA9 \xE2\x82\xAC \xF0\x9F\x98\x80"),
            "tasse \xC3\xA0 caf\xC3\xA9 \xE2\x82\xAC \xF0\x9F\x98\x80");
  EXPECT_EQ(LogSafe(""), "");
}

TEST(LogSafe, EscapesNewlinesControlsAndTerminalSequences) {
  EXPECT_EQ(LogSafe("a\nb\rc\td"), "a\\nb\\rc\\td");
  EXPECT_EQ(LogSafe("back\\slash"), "back\\\\slash");
  EXPECT_EQ(LogSafe("\x1b[31mred\x1b[0m"), "\\x1b[31mred\\x1b[0m");
  EXPECT_EQ(LogSafe(std::string("nul\0"
                                "bell\x07"
                                "del\x7f",
                                13)),
            "nul\\x00bell\\x07del\\x7f");
  // C1 controls (here CSI, U+009B), line separators and bidirectional overrides, byte by byte.
  EXPECT_EQ(LogSafe("\xC2\x9B"
                    "2J"),
            "\\xc2\\x9b2J");
  EXPECT_EQ(LogSafe("x\xE2\x80\xA8y"), "x\\xe2\\x80\\xa8y");
  EXPECT_EQ(LogSafe("abc\xE2\x80\xAE"
                    "fed"),
            "abc\\xe2\\x80\\xaefed");
}

TEST(LogSafe, EscapesInvalidUtf8ByteByByte) {
  EXPECT_EQ(LogSafe("\xFF\xFE"), "\\xff\\xfe");
  EXPECT_EQ(LogSafe("stray \x80 continuation"), "stray \\x80 continuation");
  EXPECT_EQ(LogSafe("cut \xE2\x82"), "cut \\xe2\\x82");
  EXPECT_EQ(LogSafe("overlong \xC0\xAF"), "overlong \\xc0\\xaf");
  EXPECT_EQ(LogSafe("surrogate \xED\xA0\x80"), "surrogate \\xed\\xa0\\x80");
  EXPECT_EQ(LogSafe("beyond \xF4\x90\x80\x80"), "beyond \\xf4\\x90\\x80\\x80");
}

TEST(LogSafe, CapsTheLengthAtABoundaryWithAnEllipsis) {
  const std::string ellipsis = "\xE2\x80\xA6";
  EXPECT_EQ(LogSafe("abcdef", 6), "abcdef");
  EXPECT_EQ(LogSafe("abcdefg", 6), "abcdef" + ellipsis);
  // An escape is never cut in half: "ab\n" escaped is 4 bytes, over a cap of 3.
  EXPECT_EQ(LogSafe("ab\ncd", 3), "ab" + ellipsis);
  // Nor is a multi-byte character.
  EXPECT_EQ(LogSafe("a\xC3\xA9z", 2), "a" + ellipsis);
  EXPECT_EQ(LogSafe("anything", 0), ellipsis);
  const std::string flood(100000, '\n');
  const std::string safe = LogSafe(flood);
  EXPECT_LE(safe.size(), kLogSafeMaxBytes + ellipsis.size());
  EXPECT_EQ(safe.substr(safe.size() - ellipsis.size()), ellipsis);
  EXPECT_EQ(safe.find('\n'), std::string::npos);
}

// ---------------------------------------------------------------------------------------------
// Endpoint exposure.

TEST(EndpointExposure, LoopbackAndLocalTransportsStayOnThisMachine) {
  for (const char* endpoint :
       {"inproc://frames", "ipc:///tmp/toch", "tcp://127.0.0.1:5555", "tcp://127.0.0.1:*",
        "tcp://127.1.2.3:5555", "tcp://localhost:5555", "tcp://LocalHost:5555", "tcp://[::1]:5555",
        "tcp://[::ffff:127.0.0.1]:5555", "tcp://192.168.1.5:0;127.0.0.1:5555"}) {
    EXPECT_FALSE(ReachesBeyondLoopback(endpoint)) << endpoint;
  }
}

TEST(EndpointExposure, WildcardsOtherAddressesAndHostNamesReachBeyond) {
  for (const char* endpoint :
       {"tcp://*:5555", "tcp://0.0.0.0:5555", "tcp://[::]:5555", "tcp://192.168.1.5:5555",
        "tcp://10.0.0.1:*", "tcp://128.0.0.1:5555", "tcp://[2001:db8::1]:5555", "tcp://[::2]:5555",
        "tcp://[::ffff:10.0.0.1]:5555", "tcp://tracker.lan:5555",
        "tcp://localhost.example.com:5555", "tcp://eth0:5555", "tcp://127.0.0.1:0;10.0.0.2:5555",
        "pgm://eth0;239.192.1.1:5555", "udp://127.0.0.1:5555", "tcp://127.0.0.1", "tcp://[::1",
        "not an endpoint", ""}) {
    EXPECT_TRUE(ReachesBeyondLoopback(endpoint)) << endpoint;
  }
}

}  // namespace
}  // namespace toch::transports
