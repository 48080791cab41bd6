#include "toch/transports/curve.h"

#include <fcntl.h>
#include <spdlog/spdlog.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zmq.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <string_view>
#include <utility>

namespace toch::transports {
namespace {

constexpr std::size_t kZ85KeyLength = 40;
constexpr std::string_view kHowToMake =
    "make a key pair with `toch keygen --out DIR/NAME`, which writes NAME.key (public) and "
    "NAME.key_secret (secret)";

std::string Trim(std::string_view text) {
  const auto is_space = [](char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n'; };
  while (!text.empty() && is_space(text.front())) text.remove_prefix(1);
  while (!text.empty() && is_space(text.back())) text.remove_suffix(1);
  return std::string(text);
}

[[noreturn]] void ThrowKeyFileError(const std::string& path, const std::string& problem) {
  throw KeyFileError("CURVE key file '" + path + "': " + problem +
                     ". Fix: " + std::string(kHowToMake) + ", and name the right file");
}

bool IsZ85Key(const std::string& key) {
  if (key.size() != kZ85KeyLength) return false;
  std::array<std::uint8_t, 32> decoded{};
  return zmq_z85_decode(decoded.data(), key.c_str()) != nullptr;
}

// The values of the `public-key` and `secret-key` lines of `path`.
struct KeyLines {
  std::optional<std::string> public_key;
  std::optional<std::string> secret_key;
};

KeyLines ReadKeyLines(const std::string& path) {
  std::error_code error;
  if (std::filesystem::is_directory(path, error)) ThrowKeyFileError(path, "it is a directory");
  std::ifstream file(path);
  if (!file) {
    ThrowKeyFileError(path, std::string("cannot be opened (") + std::strerror(errno) + ")");
  }
  KeyLines keys;
  std::string line;
  for (int number = 1; std::getline(file, line); ++number) {
    const std::string trimmed = Trim(line);
    if (trimmed.empty() || trimmed.front() == '#') continue;
    std::string name;
    std::optional<std::string>* slot = nullptr;
    if (trimmed.rfind("public-key", 0) == 0) {
      name = "public-key";
      slot = &keys.public_key;
    } else if (trimmed.rfind("secret-key", 0) == 0) {
      name = "secret-key";
      slot = &keys.secret_key;
    } else {
      continue;
    }
    const std::size_t equals = trimmed.find('=', name.size());
    if (equals == std::string::npos ||
        !Trim(trimmed.substr(name.size(), equals - name.size())).empty()) {
      ThrowKeyFileError(path, "line " + std::to_string(number) + " is not `" + name +
                                  " = \"<40-character Z85 key>\"`");
    }
    std::string value = Trim(trimmed.substr(equals + 1));
    if (value.size() >= 2 && value.front() == '"' && value.back() == '"') {
      value = value.substr(1, value.size() - 2);
    }
    if (!IsZ85Key(value)) {
      ThrowKeyFileError(path, "the " + name + " on line " + std::to_string(number) +
                                  " is not a 40-character Z85 key (" +
                                  (value.size() == kZ85KeyLength
                                       ? std::string("it has characters outside Z85's alphabet")
                                       : "it has " + std::to_string(value.size()) + " characters") +
                                  ")");
    }
    if (slot->has_value()) {
      ThrowKeyFileError(path, "it has more than one " + name + " line");
    }
    *slot = std::move(value);
  }
  if (file.bad()) ThrowKeyFileError(path, "cannot be read");
  return keys;
}

void WriteFile(const std::string& path, const std::string& text, mode_t mode) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, mode);
  if (fd < 0) {
    const int error = errno;
    if (error == EEXIST) {
      throw KeyFileError("CURVE key file '" + path +
                         "' exists already. Fix: keep it, remove it first, or choose another "
                         "--out name (a new pair never overwrites a key)");
    }
    throw KeyFileError("CURVE key file '" + path + "': cannot be created (" + std::strerror(error) +
                       "). Fix: --out must name a file in an existing, "
                       "writable directory");
  }
  // The mode is applied whatever the umask: a secret key file must stay private.
  const bool ok = ::fchmod(fd, mode) == 0 &&
                  ::write(fd, text.data(), text.size()) == static_cast<ssize_t>(text.size());
  const int error = errno;
  const bool closed = ::close(fd) == 0;
  if (!ok || !closed) {
    ::unlink(path.c_str());
    throw KeyFileError("CURVE key file '" + path + "': cannot be written (" + std::strerror(error) +
                       ")");
  }
}

}  // namespace

CurveOptions CurveOptions::Server(std::string secret_key_file, std::string authorized_keys_dir) {
  CurveOptions options;
  options.role = CurveRole::kServer;
  options.secret_key_file = std::move(secret_key_file);
  options.authorized_keys_dir = std::move(authorized_keys_dir);
  return options;
}

CurveOptions CurveOptions::Client(std::string server_public_key_file, std::string secret_key_file) {
  CurveOptions options;
  options.role = CurveRole::kClient;
  options.server_public_key_file = std::move(server_public_key_file);
  options.secret_key_file = std::move(secret_key_file);
  return options;
}

Status CurveOptions::Validate() const {
  if (secret_key_file.empty()) {
    return Status::Error(
        "CurveOptions::secret_key_file is empty. Violated constraint: both roles need their own "
        "secret key file (" +
        std::string(kHowToMake) + ")");
  }
  if (role == CurveRole::kServer && !server_public_key_file.empty()) {
    return Status::Error("CurveOptions::server_public_key_file = '" + server_public_key_file +
                         "' for a server. Violated constraint: only a client names the server's "
                         "public key");
  }
  if (role == CurveRole::kClient && server_public_key_file.empty()) {
    return Status::Error(
        "CurveOptions::server_public_key_file is empty for a client. Violated constraint: a "
        "client needs the server's public key file (the server's NAME.key)");
  }
  if (role == CurveRole::kClient && !authorized_keys_dir.empty()) {
    return Status::Error("CurveOptions::authorized_keys_dir = '" + authorized_keys_dir +
                         "' for a client. Violated constraint: only a server authorises clients");
  }
  return Status::Ok();
}

bool CurveAvailable() { return zmq_has("curve") != 0; }

void RequireCurve(const std::string& what_needs_it) {
  if (CurveAvailable()) return;
  throw TransportError(what_needs_it +
                       " needs CURVE, but this libzmq was built without it. Fix: install a libzmq "
                       "built with libsodium (Debian's libzmq5 is), or leave CURVE off");
}

std::string ReadCurvePublicKeyFile(const std::string& path) {
  KeyLines keys = ReadKeyLines(path);
  if (!keys.public_key) ThrowKeyFileError(path, "it has no `public-key = \"...\"` line");
  return *keys.public_key;
}

CurveKeyPair ReadCurveSecretKeyFile(const std::string& path) {
  KeyLines keys = ReadKeyLines(path);
  if (!keys.secret_key) {
    ThrowKeyFileError(path,
                      "it has no `secret-key = \"...\"` line (is it the public NAME.key instead of "
                      "the secret NAME.key_secret?)");
  }
  RequireCurve("Reading the CURVE secret key file '" + path + "'");
  std::array<char, kZ85KeyLength + 1> derived{};
  if (zmq_curve_public(derived.data(), keys.secret_key->c_str()) != 0) {
    ThrowKeyFileError(path, "its secret key is not a valid CURVE key");
  }
  if (keys.public_key && *keys.public_key != derived.data()) {
    ThrowKeyFileError(path, "its public-key does not belong to its secret-key");
  }
  struct stat status {};
  if (::stat(path.c_str(), &status) == 0 && (status.st_mode & (S_IRWXG | S_IRWXO)) != 0) {
    spdlog::warn("CURVE secret key file '{}' may be read by other users; fix: chmod 600 '{}'", path,
                 path);
  }
  return CurveKeyPair{derived.data(), *keys.secret_key};
}

std::vector<std::string> ReadAuthorizedKeysDir(const std::string& dir) {
  std::error_code error;
  if (!std::filesystem::is_directory(dir, error)) {
    throw KeyFileError("CURVE authorised keys directory '" + dir +
                       "' is not a directory. Fix: name a directory holding the authorised "
                       "clients' public key files (NAME.key, as `toch keygen` writes them)");
  }
  std::vector<std::filesystem::path> files;
  for (std::filesystem::directory_iterator it(dir, error), end; !error && it != end;
       it.increment(error)) {
    if (it->path().extension() == ".key" && it->is_regular_file()) files.push_back(it->path());
  }
  if (error) {
    throw KeyFileError("CURVE authorised keys directory '" + dir + "' cannot be read (" +
                       error.message() + ")");
  }
  if (files.empty()) {
    throw KeyFileError("CURVE authorised keys directory '" + dir +
                       "' holds no *.key file, so no client could connect. Fix: copy the "
                       "clients' public key files (NAME.key) into it");
  }
  std::sort(files.begin(), files.end());
  std::vector<std::string> keys;
  for (const std::filesystem::path& file : files) keys.push_back(ReadCurvePublicKeyFile(file));
  return keys;
}

CurveKeyFiles WriteCurveKeyPair(const std::string& base) {
  RequireCurve("Making a CURVE key pair");
  if (base.empty()) {
    throw KeyFileError("CURVE key pair: the output name is empty. Fix: give --out DIR/NAME");
  }
  std::array<char, kZ85KeyLength + 1> public_key{};
  std::array<char, kZ85KeyLength + 1> secret_key{};
  if (zmq_curve_keypair(public_key.data(), secret_key.data()) != 0) {
    throw TransportError(std::string("CURVE key pair: libzmq cannot make one: ") +
                         zmq_strerror(zmq_errno()));
  }
  CurveKeyFiles files{base + ".key", base + ".key_secret"};
  const std::string public_line = std::string("    public-key = \"") + public_key.data() + "\"\n";
  WriteFile(files.secret_key_file,
            "# toch CURVE secret key: keep it private, never copy it to another host.\n"
            "curve\n" +
                public_line + "    secret-key = \"" + secret_key.data() + "\"\n",
            0600);
  try {
    WriteFile(files.public_key_file,
              "# toch CURVE public key: give it to the peers that must trust this key.\n"
              "curve\n" +
                  public_line,
              0644);
  } catch (...) {
    ::unlink(files.secret_key_file.c_str());
    throw;
  }
  return files;
}

}  // namespace toch::transports
