#pragma once

/// CURVE: ZeroMQ's own encryption and authentication (CurveZMQ, RFC 26), opted into per socket.
///
/// A socket takes one of two roles, independent of whether it binds or connects:
/// - the **server** holds its own key pair; every connection to it is encrypted. With an
///   authorised-keys directory it also accepts only the clients whose public key is listed there;
///   without one, any client that knows the server's public key may connect.
/// - the **client** holds its own key pair and the server's public key, and connects only to the
///   server that holds the matching secret key.
/// Usually the publisher of a stream is the server and its subscribers are clients.
///
/// Key files are text, in the format of ZeroMQ's certificates (czmq's `zcert`, pyzmq's
/// `zmq.auth.create_certificates`, which also read ours). Lines are trimmed; blank lines and lines
/// that start with `#` are ignored, as are other lines, such as `curve` and `metadata`:
///
///     # toch CURVE public key
///     curve
///         public-key = "<40-character Z85 public key>"
///
/// A secret key file (`NAME.key_secret`) has a `public-key` line and a
/// `secret-key = "<40-character Z85 secret key>"` line; its public key must belong to its secret
/// key. A public key file (`NAME.key`) has the `public-key` line only, and is what peers are
/// given. Keys are Z85 text (ZeroMQ RFC 32) of 32 bytes, as `zmq_curve_keypair` makes them; the
/// quotes are optional. `WriteCurveKeyPair` (`toch keygen`) writes such a pair.
///
/// Functions that read or write key files throw `KeyFileError`, whose message names the file, what
/// is wrong with it and how to make a good one.

#include <string>
#include <vector>

#include "toch/core/status.h"
#include "toch/transports/transport_error.h"

namespace toch::transports {

/// A key file that is missing, unreadable, malformed, or would be overwritten.
class KeyFileError : public TransportError {
 public:
  using TransportError::TransportError;
};

/// The side of the CURVE handshake that a socket takes.
enum class CurveRole { kServer, kClient };

/// CURVE settings of one socket (`Publisher::Options::curve`, `Subscriber::Options::curve`).
struct CurveOptions {
  CurveRole role = CurveRole::kServer;
  /// The socket's own secret key file, in either role.
  std::string secret_key_file;
  /// Client only: the server's public key file.
  std::string server_public_key_file;
  /// Server only, optional: a directory whose `*.key` files are the public keys of the clients
  /// allowed in (other files are ignored). Read once, when the socket opens. Empty: every client
  /// that knows the server's public key is allowed in.
  std::string authorized_keys_dir;

  /// A server with its secret key file and, optionally, the authorised clients' directory.
  static CurveOptions Server(std::string secret_key_file, std::string authorized_keys_dir = {});
  /// A client of the server whose public key file is given, with its own secret key file.
  static CurveOptions Client(std::string server_public_key_file, std::string secret_key_file);

  /// Ok when the fields that `role` needs are set and the others are empty; otherwise an error
  /// naming the field and the rule it breaks. Does not read the files.
  Status Validate() const;
};

/// A key pair as Z85 text, 40 characters each.
struct CurveKeyPair {
  std::string public_key;
  std::string secret_key;
};

/// The two files of a key pair written by `WriteCurveKeyPair`.
struct CurveKeyFiles {
  std::string public_key_file;
  std::string secret_key_file;
};

/// True when the libzmq in use was built with CURVE (`zmq_has("curve")`, which needs libsodium).
bool CurveAvailable();

/// Throws `TransportError` naming `what_needs_it` and the fix when `CurveAvailable()` is false.
void RequireCurve(const std::string& what_needs_it);

/// The public key of a public key file, or of a secret key file (its `public-key` line).
std::string ReadCurvePublicKeyFile(const std::string& path);

/// The key pair of a secret key file, its public key checked against its secret key. Logs a
/// warning when others than its owner may read the file.
CurveKeyPair ReadCurveSecretKeyFile(const std::string& path);

/// The public keys of every `*.key` file in `dir`, in file name order. Throws `KeyFileError` when
/// `dir` is not a readable directory, holds no `*.key` file, or one of them is malformed.
std::vector<std::string> ReadAuthorizedKeysDir(const std::string& dir);

/// Makes a new key pair and writes it to `<base>.key` (public, mode 0644) and `<base>.key_secret`
/// (secret, mode 0600). The directory of `base` must exist. Never overwrites: throws
/// `KeyFileError` when either file exists. Also throws `TransportError` when CURVE is unavailable.
CurveKeyFiles WriteCurveKeyPair(const std::string& base);

}  // namespace toch::transports
