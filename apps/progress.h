#pragma once

/// A one-line progress bar on stderr: done/total, rate and ETA. On a terminal it redraws in place
/// at most 10 times a second; otherwise (a log file, CI) it prints one line every 30 s and the
/// final line, so that a long run's log shows its progress.

#include <chrono>
#include <string>

namespace toch::app {

class ProgressBar {
 public:
  ProgressBar(std::string label, long total);
  /// Marks `n` more items done; `note` is shown after the rate (a loss, say).
  void Advance(long n = 1, const std::string& note = "");
  /// Prints the final state and a newline.
  void Finish();

 private:
  void Draw(bool final);

  std::string label_;
  long total_;
  long done_ = 0;
  std::string note_;
  bool tty_;
  std::chrono::steady_clock::time_point start_, last_draw_;
};

}  // namespace toch::app
