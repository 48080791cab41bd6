#pragma once

/// The commands' names for the wire-to-refiner conversions, which live with the evaluator
/// (toch/eval/stream_frame.h).

#include "toch/eval/stream_frame.h"

namespace toch::app {

using eval::ToRefinedMsg;
using eval::ToStageTimes;
using eval::ToStreamFrame;

}  // namespace toch::app
