// `toch keygen`: makes a CURVE key pair for encrypted, authenticated sockets
// (transports/curve.h).

#include <cstdio>
#include <memory>
#include <string>

#include "commands.h"
#include "toch/transports/curve.h"

namespace toch::app {
namespace {

void RunKeygen(const std::string& out) {
  const transports::CurveKeyFiles files = transports::WriteCurveKeyPair(out);
  std::printf("keygen: public key %s (give it to peers), secret key %s (keep it private)\n",
              files.public_key_file.c_str(), files.secret_key_file.c_str());
  std::printf("public-key = \"%s\"\n",
              transports::ReadCurvePublicKeyFile(files.public_key_file).c_str());
}

}  // namespace

void RegisterKeygenCommand(CLI::App& app) {
  auto out = std::make_shared<std::string>();
  auto* cmd = app.add_subcommand(
      "keygen",
      "Make a CURVE key pair: DIR/NAME.key (the public key, for the peers that must trust this "
      "one: a server's goes to its clients, a client's into the server's authorised keys "
      "directory) and DIR/NAME.key_secret (the secret key, mode 0600). Existing files are never "
      "overwritten. The format is ZeroMQ's certificate format, which pyzmq's zmq.auth also "
      "reads.");
  cmd->add_option("--out", *out, "DIR/NAME of the two files to write; DIR must exist")->required();
  cmd->callback([out] { RunKeygen(*out); });
}

}  // namespace toch::app
