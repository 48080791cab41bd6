#include "progress.h"

#include <unistd.h>

#include <cstdio>

namespace toch::app {

ProgressBar::ProgressBar(std::string label, long total)
    : label_(std::move(label)),
      total_(total),
      tty_(isatty(STDERR_FILENO) != 0),
      start_(std::chrono::steady_clock::now()),
      last_draw_(start_) {}

void ProgressBar::Advance(long n, const std::string& note) {
  done_ += n;
  note_ = note;
  const auto now = std::chrono::steady_clock::now();
  if (tty_ ? now - last_draw_ > std::chrono::milliseconds(100)
           : now - last_draw_ > std::chrono::seconds(30)) {
    last_draw_ = now;
    Draw(!tty_);
  }
}

void ProgressBar::Finish() { Draw(true); }

void ProgressBar::Draw(bool final) {
  constexpr int kWidth = 30;
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const double fraction = total_ > 0 ? static_cast<double>(done_) / static_cast<double>(total_) : 1;
  const double rate = seconds > 0 ? static_cast<double>(done_) / seconds : 0.0;
  const double eta = rate > 0 ? static_cast<double>(total_ - done_) / rate : 0.0;
  const int filled = static_cast<int>(fraction * kWidth);
  std::string bar(static_cast<size_t>(filled), '#');
  bar.resize(kWidth, '.');
  std::fprintf(stderr, "%s%s [%s] %ld/%ld %.1f it/s ETA %.0fs %s%s", tty_ ? "\r" : "",
               label_.c_str(), bar.c_str(), done_, total_, rate, eta, note_.c_str(),
               final ? "\n" : "");
  std::fflush(stderr);
}

}  // namespace toch::app
