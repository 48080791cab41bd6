// libFuzzer target for the wire v1 decoders, every entry point of codec.h: whatever the bytes,
// each decoder returns either a message that passes `Validate` or an error with a message, and a
// message it accepts survives a second round through `Encode`. Frames are decoded twice: with the
// embedded hand for both sides, and with a MANO-like set (a mean pose, a PCA basis, a left model
// of its own) under which revision 1.1's `pose_space: "mean"` and `pca` forms convert rather than
// being `unsupported`.
//
// The seed corpus is tests/fuzz/corpus (tests/fuzz/README.md).

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "toch/core/hand_model.h"
#include "toch/core/hand_set.h"
#include "toch/transports/codec.h"

namespace {

/// The embedded hand with MANO's extras: a mean articulation and a full PCA basis, and its mirror
/// as the left model.
const toch::HandSet& ManoLikeHands() {
  static const toch::HandSet hands = [] {
    toch::HandModelData right = toch::HandModel::Default().data();
    right.hands_mean = Eigen::VectorXd::Constant(45, 0.1);
    right.hands_components = 0.5 * Eigen::MatrixXd::Identity(45, 45);
    const toch::HandModelData left = toch::Mirrored(right);
    return toch::HandSet(toch::HandModel(right, "fuzz right"), toch::HandModel(left, "fuzz left"));
  }();
  return hands;
}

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
  Check(DecodeFrame(bytes, ManoLikeHands()),
        [](std::string_view b) { return DecodeFrame(b, ManoLikeHands()); });
  Check(DecodeRefined(bytes), DecodeRefined);
  Check(DecodeStats(bytes), DecodeStats);
  Check(DecodeReady(bytes), DecodeReady);
  Check(DecodeObject(bytes), DecodeObject);
  return 0;
}
