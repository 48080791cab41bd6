// Tests of the security side of toch::transports: CURVE key files and encrypted, authenticated
// endpoints over real loopback sockets, the classification of exposed endpoints, and log-safe
// text.

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <optional>
#include <string>
#include <vector>
#include <zmq.hpp>

#include "toch/transports/curve.h"
#include "toch/transports/endpoint_exposure.h"
#include "toch/transports/log_safe.h"
#include "toch/transports/zmq_endpoints.h"

namespace toch::transports {
namespace {

namespace fs = std::filesystem;

/// Publishing attempts while waiting for a subscriber to join; each waits `kPollTimeout`.
constexpr int kMaxJoinAttempts = 300;
constexpr std::chrono::milliseconds kPollTimeout{10};
/// Publishing attempts during which a subscriber that must not receive is watched.
constexpr int kDeafAttempts = 50;
constexpr const char* kTopic = "frame";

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

// ---------------------------------------------------------------------------------------------
// CURVE key files.

// A fresh directory under the system's temporary directory, removed with its files.
class TempDir {
 public:
  TempDir() {
    std::string pattern = (fs::temp_directory_path() / "toch-curve-test-XXXXXX").string();
    if (::mkdtemp(pattern.data()) == nullptr) throw std::runtime_error("mkdtemp failed");
    path_ = pattern;
  }
  ~TempDir() {
    std::error_code ignored;
    fs::remove_all(path_, ignored);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  std::string File(const std::string& name) const { return (path_ / name).string(); }

 private:
  fs::path path_;
};

void WriteText(const std::string& path, const std::string& text) { std::ofstream(path) << text; }

// Expects `call` to throw a `KeyFileError` whose message names `path`, contains `problem` and
// tells how to make a good file.
template <typename Call>
void ExpectKeyFileError(Call call, const std::string& path, const std::string& problem) {
  try {
    call();
    ADD_FAILURE() << "no error for " << path;
  } catch (const KeyFileError& e) {
    const std::string message = e.what();
    EXPECT_NE(message.find("'" + path + "'"), std::string::npos) << message;
    EXPECT_NE(message.find(problem), std::string::npos) << message;
    EXPECT_NE(message.find("Fix: "), std::string::npos) << message;
  }
}

TEST(CurveKeyFiles, CurveIsAvailable) { EXPECT_TRUE(CurveAvailable()); }

TEST(CurveKeyFiles, AWrittenPairReadsBackWithAPrivateSecretFile) {
  TempDir dir;
  const CurveKeyFiles files = WriteCurveKeyPair(dir.File("server"));
  EXPECT_EQ(files.public_key_file, dir.File("server.key"));
  EXPECT_EQ(files.secret_key_file, dir.File("server.key_secret"));
  const CurveKeyPair pair = ReadCurveSecretKeyFile(files.secret_key_file);
  EXPECT_EQ(pair.public_key.size(), 40u);
  EXPECT_EQ(pair.secret_key.size(), 40u);
  EXPECT_NE(pair.public_key, pair.secret_key);
  EXPECT_EQ(ReadCurvePublicKeyFile(files.public_key_file), pair.public_key);
  EXPECT_EQ(ReadCurvePublicKeyFile(files.secret_key_file), pair.public_key);
  struct stat status {};
  ASSERT_EQ(::stat(files.secret_key_file.c_str(), &status), 0);
  EXPECT_EQ(status.st_mode & 0777, 0600u);
  // The public file holds no secret.
  std::ifstream public_file(files.public_key_file);
  const std::string text((std::istreambuf_iterator<char>(public_file)), {});
  EXPECT_EQ(text.find(pair.secret_key), std::string::npos);
  EXPECT_EQ(text.find("secret-key"), std::string::npos);
  // A second pair differs.
  EXPECT_NE(ReadCurveSecretKeyFile(WriteCurveKeyPair(dir.File("other")).secret_key_file).public_key,
            pair.public_key);
}

TEST(CurveKeyFiles, AHandWrittenFileInTheCertificateFormatReads) {
  TempDir dir;
  const CurveKeyPair pair =
      ReadCurveSecretKeyFile(WriteCurveKeyPair(dir.File("a")).secret_key_file);
  const std::string path = dir.File("hand.key");
  WriteText(path,
            "#   ZeroMQ CURVE Public Certificate\n\nmetadata\n    name = \"tracker\"\ncurve\n"
            "\tpublic-key=" +
                pair.public_key + "  \r\n");
  EXPECT_EQ(ReadCurvePublicKeyFile(path), pair.public_key);
}

TEST(CurveKeyFiles, BadFilesNameTheFileTheProblemAndTheFix) {
  TempDir dir;
  const CurveKeyFiles good = WriteCurveKeyPair(dir.File("good"));
  const CurveKeyPair pair = ReadCurveSecretKeyFile(good.secret_key_file);
  const CurveKeyPair other =
      ReadCurveSecretKeyFile(WriteCurveKeyPair(dir.File("other")).secret_key_file);

  const std::string missing = dir.File("missing.key_secret");
  ExpectKeyFileError([&] { ReadCurveSecretKeyFile(missing); }, missing, "cannot be opened");
  ExpectKeyFileError([&] { ReadCurveSecretKeyFile(good.public_key_file); }, good.public_key_file,
                     "is it the public NAME.key");
  const std::string empty = dir.File("empty.key");
  WriteText(empty, "# nothing here\n");
  ExpectKeyFileError([&] { ReadCurvePublicKeyFile(empty); }, empty, "no `public-key");
  const std::string truncated = dir.File("truncated.key");
  WriteText(truncated, "curve\n    public-key = \"" + pair.public_key.substr(0, 39) + "\"\n");
  ExpectKeyFileError([&] { ReadCurvePublicKeyFile(truncated); }, truncated,
                     "not a 40-character Z85 key (it has 39 characters)");
  const std::string not_z85 = dir.File("not_z85.key");
  WriteText(not_z85, "public-key = \"" + std::string(40, '~') + "\"\n");
  ExpectKeyFileError([&] { ReadCurvePublicKeyFile(not_z85); }, not_z85,
                     "it has characters outside Z85's alphabet");
  const std::string mismatched = dir.File("mismatched.key_secret");
  WriteText(mismatched, "public-key = \"" + other.public_key + "\"\nsecret-key = \"" +
                            pair.secret_key + "\"\n");
  ExpectKeyFileError([&] { ReadCurveSecretKeyFile(mismatched); }, mismatched,
                     "does not belong to its secret-key");
  const std::string twice = dir.File("twice.key");
  WriteText(twice, "public-key = \"" + pair.public_key + "\"\npublic-key = \"" + other.public_key +
                       "\"\n");
  ExpectKeyFileError([&] { ReadCurvePublicKeyFile(twice); }, twice, "more than one public-key");
  ExpectKeyFileError([&] { ReadCurvePublicKeyFile(dir.File("")); }, dir.File(""),
                     "it is a directory");

  // Never overwritten.
  const std::string before = ReadCurveSecretKeyFile(good.secret_key_file).secret_key;
  try {
    WriteCurveKeyPair(dir.File("good"));
    ADD_FAILURE() << "a key pair was overwritten";
  } catch (const KeyFileError& e) {
    EXPECT_NE(std::string(e.what()).find("exists already"), std::string::npos) << e.what();
  }
  EXPECT_EQ(ReadCurveSecretKeyFile(good.secret_key_file).secret_key, before);
  ExpectKeyFileError([&] { WriteCurveKeyPair(dir.File("no/such/dir/name")); },
                     dir.File("no/such/dir/name.key_secret"), "cannot be created");
}

TEST(CurveKeyFiles, AuthorisedKeysAreTheKeyFilesOfADirectory) {
  TempDir dir;
  fs::create_directory(dir.File("clients"));
  const std::string a =
      ReadCurvePublicKeyFile(WriteCurveKeyPair(dir.File("clients/a")).public_key_file);
  const std::string b =
      ReadCurvePublicKeyFile(WriteCurveKeyPair(dir.File("clients/b")).public_key_file);
  // Secret files and other files in the directory are not keys.
  WriteText(dir.File("clients/README"), "the tracker hosts' keys\n");
  EXPECT_EQ(ReadAuthorizedKeysDir(dir.File("clients")), (std::vector<std::string>{a, b}));

  fs::create_directory(dir.File("none"));
  try {
    ReadAuthorizedKeysDir(dir.File("none"));
    ADD_FAILURE() << "an empty directory was accepted";
  } catch (const KeyFileError& e) {
    EXPECT_NE(std::string(e.what()).find("holds no *.key file"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ReadAuthorizedKeysDir(dir.File("absent")), KeyFileError);
  WriteText(dir.File("clients/broken.key"), "public-key = \"short\"\n");
  ExpectKeyFileError([&] { ReadAuthorizedKeysDir(dir.File("clients")); },
                     dir.File("clients/broken.key"), "not a 40-character Z85 key");
}

TEST(CurveKeyFiles, OptionsNeedTheFilesOfTheirRole) {
  EXPECT_TRUE(CurveOptions::Server("s.key_secret").Validate().ok());
  EXPECT_TRUE(CurveOptions::Server("s.key_secret", "clients").Validate().ok());
  EXPECT_TRUE(CurveOptions::Client("s.key", "c.key_secret").Validate().ok());
  EXPECT_NE(CurveOptions::Server("").Validate().message().find("secret_key_file is empty"),
            std::string::npos);
  EXPECT_NE(CurveOptions::Client("", "c.key_secret")
                .Validate()
                .message()
                .find("server_public_key_file is empty for a client"),
            std::string::npos);
  CurveOptions client = CurveOptions::Client("s.key", "c.key_secret");
  client.authorized_keys_dir = "clients";
  EXPECT_FALSE(client.Validate().ok());
  Subscriber::Options options;
  options.curve = CurveOptions::Client("", "c.key_secret");
  EXPECT_EQ(options.Validate().message().rfind("Subscriber::Options::curve: ", 0), 0u)
      << options.Validate().message();
}

// ---------------------------------------------------------------------------------------------
// CURVE endpoints over loopback.

class CurveEndpoints : public ::testing::Test {
 protected:
  CurveEndpoints() {
    server_ = WriteCurveKeyPair(dir_.File("server"));
    fs::create_directory(dir_.File("clients"));
    client_ = WriteCurveKeyPair(dir_.File("clients/client"));
    stranger_ = WriteCurveKeyPair(dir_.File("stranger"));
  }

  Publisher::Options ServerOptions(bool with_authorized_keys) const {
    Publisher::Options options;
    options.curve = CurveOptions::Server(server_.secret_key_file,
                                         with_authorized_keys ? dir_.File("clients") : "");
    return options;
  }

  static Subscriber::Options ClientOptions(const std::string& server_public_key_file,
                                           const std::string& secret_key_file) {
    Subscriber::Options options;
    options.curve = CurveOptions::Client(server_public_key_file, secret_key_file);
    return options;
  }

  // Publishes until `subscriber` receives (true), at most `attempts` times.
  static bool PublishUntilReceived(Publisher& publisher, Subscriber& subscriber,
                                   int attempts = kMaxJoinAttempts) {
    for (int attempt = 0; attempt < attempts; ++attempt) {
      publisher.Publish(kTopic, "payload");
      if (std::optional<Received> received = subscriber.Receive(kPollTimeout)) {
        return received->payload == "payload";
      }
    }
    return false;
  }

  // Checks that `deaf` receives nothing while `listener` (a trusted client of the same publisher)
  // keeps receiving what is published.
  static void ExpectDeafWhileOthersReceive(Publisher& publisher, Subscriber& listener,
                                           Subscriber& deaf) {
    ASSERT_TRUE(PublishUntilReceived(publisher, listener));
    int heard = 0;
    for (int attempt = 0; attempt < kDeafAttempts; ++attempt) {
      publisher.Publish(kTopic, "payload");
      if (listener.Receive(kPollTimeout)) ++heard;
      EXPECT_FALSE(deaf.Receive(kPollTimeout).has_value()) << "attempt " << attempt;
    }
    EXPECT_GT(heard, 0);
  }

  TempDir dir_;
  CurveKeyFiles server_;
  CurveKeyFiles client_;
  CurveKeyFiles stranger_;
  zmq::context_t context_;
};

TEST_F(CurveEndpoints, AClientWithTheServersKeyReceives) {
  Publisher publisher(context_, "tcp://127.0.0.1:*", ServerOptions(false));
  Subscriber subscriber(context_, publisher.endpoint(), {kTopic},
                        ClientOptions(server_.public_key_file, stranger_.secret_key_file));
  EXPECT_TRUE(PublishUntilReceived(publisher, subscriber));
  EXPECT_EQ(subscriber.counters().handshake_failures, 0u);
}

TEST_F(CurveEndpoints, AnAuthorisedClientReceives) {
  Publisher publisher(context_, "tcp://127.0.0.1:*", ServerOptions(true));
  Subscriber subscriber(context_, publisher.endpoint(), {kTopic},
                        ClientOptions(server_.public_key_file, client_.secret_key_file));
  EXPECT_TRUE(PublishUntilReceived(publisher, subscriber));
}

TEST_F(CurveEndpoints, ASubscriberWithoutCurveReceivesNothing) {
  Publisher publisher(context_, "tcp://127.0.0.1:*", ServerOptions(true));
  Subscriber listener(context_, publisher.endpoint(), {kTopic},
                      ClientOptions(server_.public_key_file, client_.secret_key_file));
  Subscriber plain(context_, publisher.endpoint(), {kTopic});
  ExpectDeafWhileOthersReceive(publisher, listener, plain);
}

TEST_F(CurveEndpoints, AClientWhoseKeyIsNotAuthorisedReceivesNothing) {
  Publisher publisher(context_, "tcp://127.0.0.1:*", ServerOptions(true));
  Subscriber listener(context_, publisher.endpoint(), {kTopic},
                      ClientOptions(server_.public_key_file, client_.secret_key_file));
  Subscriber stranger(context_, publisher.endpoint(), {kTopic},
                      ClientOptions(server_.public_key_file, stranger_.secret_key_file));
  ExpectDeafWhileOthersReceive(publisher, listener, stranger);
  EXPECT_GE(stranger.counters().handshake_failures, 1u);
  EXPECT_EQ(listener.counters().handshake_failures, 0u);
}

TEST_F(CurveEndpoints, AClientWithAnotherServersKeyReceivesNothing) {
  Publisher publisher(context_, "tcp://127.0.0.1:*", ServerOptions(false));
  Subscriber listener(context_, publisher.endpoint(), {kTopic},
                      ClientOptions(server_.public_key_file, client_.secret_key_file));
  Subscriber misled(context_, publisher.endpoint(), {kTopic},
                    ClientOptions(stranger_.public_key_file, client_.secret_key_file));
  ExpectDeafWhileOthersReceive(publisher, listener, misled);
}

TEST_F(CurveEndpoints, ServersOfOneContextKeepTheirOwnAuthorisedKeys) {
  // A second server that authorises the stranger only.
  fs::create_directory(dir_.File("strangers"));
  fs::copy_file(stranger_.public_key_file, dir_.File("strangers/stranger.key"));
  Publisher for_clients(context_, "tcp://127.0.0.1:*", ServerOptions(true));
  Publisher::Options options;
  options.curve = CurveOptions::Server(server_.secret_key_file, dir_.File("strangers"));
  Publisher for_strangers(context_, "tcp://127.0.0.1:*", options);

  Subscriber client(context_, for_clients.endpoint(), {kTopic},
                    ClientOptions(server_.public_key_file, client_.secret_key_file));
  Subscriber stranger(context_, for_strangers.endpoint(), {kTopic},
                      ClientOptions(server_.public_key_file, stranger_.secret_key_file));
  EXPECT_TRUE(PublishUntilReceived(for_clients, client));
  EXPECT_TRUE(PublishUntilReceived(for_strangers, stranger));
  Subscriber crossed(context_, for_strangers.endpoint(), {kTopic},
                     ClientOptions(server_.public_key_file, client_.secret_key_file));
  ExpectDeafWhileOthersReceive(for_strangers, stranger, crossed);
}

TEST_F(CurveEndpoints, AServerSubscriberAuthorisesConnectingPublishers) {
  Subscriber::Options sub_options;
  sub_options.attach = Attach::kBind;
  sub_options.curve = CurveOptions::Server(server_.secret_key_file, dir_.File("clients"));
  Subscriber subscriber(context_, "tcp://127.0.0.1:*", {kTopic}, sub_options);
  Publisher::Options pub_options;
  pub_options.attach = Attach::kConnect;
  pub_options.curve = CurveOptions::Client(server_.public_key_file, client_.secret_key_file);
  Publisher publisher(context_, subscriber.endpoint(), pub_options);
  EXPECT_TRUE(PublishUntilReceived(publisher, subscriber));
}

TEST_F(CurveEndpoints, BadKeyFilesStopTheEndpointWithTheFileNamed) {
  Publisher::Options options;
  options.curve = CurveOptions::Server(dir_.File("absent.key_secret"));
  ExpectKeyFileError([&] { Publisher(context_, "tcp://127.0.0.1:*", options); },
                     dir_.File("absent.key_secret"), "cannot be opened");
  options.curve = CurveOptions::Server(server_.public_key_file);
  ExpectKeyFileError([&] { Publisher(context_, "tcp://127.0.0.1:*", options); },
                     server_.public_key_file, "is it the public NAME.key");
  Subscriber::Options client = ClientOptions(dir_.File("absent.key"), client_.secret_key_file);
  ExpectKeyFileError([&] { Subscriber(context_, "tcp://127.0.0.1:5555", {kTopic}, client); },
                     dir_.File("absent.key"), "cannot be opened");
}

TEST_F(CurveEndpoints, ASecondZapHandlerInTheContextIsAClearError) {
  zmq::socket_t other(context_, zmq::socket_type::rep);
  other.bind("inproc://zeromq.zap.01");
  try {
    Publisher publisher(context_, "tcp://127.0.0.1:*", ServerOptions(true));
    ADD_FAILURE() << "a second ZAP handler was started";
  } catch (const TransportError& e) {
    EXPECT_NE(std::string(e.what()).find("another ZAP handler is bound"), std::string::npos)
        << e.what();
  }
  other.close();
}

}  // namespace
}  // namespace toch::transports
