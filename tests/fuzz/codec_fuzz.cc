// libFuzzer target for the wire v1 decoders: whatever the bytes, each decoder returns either a
// message that passes `Validate` or an error with a message, and a message it accepts survives a
// second round through `Encode`.

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "toch/transports/codec.h"

namespace {

template <typename Decoded, typename Decoder>
void Check(const Decoded& result, Decoder decode) {
  if (!result.ok()) {
    if (result.error().message.empty()) std::abort();
    return;
  }
  if (toch::transports::Validate(result.value())) std::abort();
  if (!decode(toch::transports::Encode(result.value())).ok()) std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace toch::transports;
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  Check(DecodeFrame(bytes), [](std::string_view b) { return DecodeFrame(b); });
  Check(DecodeRefined(bytes), DecodeRefined);
  Check(DecodeStats(bytes), DecodeStats);
  Check(DecodeObject(bytes), DecodeObject);
  return 0;
}
