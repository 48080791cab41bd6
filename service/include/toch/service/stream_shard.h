#pragma once

/// Which stream ids one `toch refine` process serves when several share the load.
///
/// Every process subscribes to every tracker and takes only the streams of its shard, so that
/// each stream's causal window lives on exactly one process, whichever publisher or host its
/// frames come from. A stream belongs to shard `StreamHash(id) mod count`, where `StreamHash` is
/// the 64-bit FNV-1a hash of the id's bytes: the same on every host and every build, so that a
/// deployment can be reasoned about (docs/DEPLOY.md).

#include <cstdint>
#include <string_view>

#include "toch/core/status.h"

namespace toch::service {

/// FNV-1a, 64 bits, of `id`'s bytes.
std::uint64_t StreamHash(std::string_view id);

struct StreamShard {
  /// This process's shard, `0 <= index < count`.
  std::uint32_t index = 0;
  /// Shards in the deployment; 1 serves every stream.
  std::uint32_t count = 1;

  /// Whether this shard serves `stream`.
  bool Owns(std::string_view stream) const { return StreamHash(stream) % count == index; }

  /// Ok when `count >= 1` and `index < count`; otherwise names the values and the rule.
  Status Validate() const;
};

}  // namespace toch::service
