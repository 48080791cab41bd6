#include "toch/service/stream_shard.h"

#include <string>

namespace toch::service {

std::uint64_t StreamHash(std::string_view id) {
  std::uint64_t hash = 0xcbf29ce484222325ull;
  for (const char c : id) {
    hash ^= static_cast<unsigned char>(c);
    hash *= 0x100000001b3ull;
  }
  return hash;
}

Status StreamShard::Validate() const {
  if (count == 0 || index >= count) {
    return Status::Error("shard = " + std::to_string(index) + " of " + std::to_string(count) +
                         ". Violated constraint: count >= 1 and 0 <= index < count");
  }
  return Status::Ok();
}

}  // namespace toch::service
