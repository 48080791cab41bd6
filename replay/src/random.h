#pragma once

/// The one random number generator of toch::replay: `std::mt19937_64` with its own conversions to
/// floating point, so that a seed gives the same numbers on every platform and standard library
/// (the standard distributions are implementation-defined).

#include <cmath>
#include <cstdint>
#include <random>

namespace toch::replay {

class Rng {
 public:
  explicit Rng(std::uint64_t seed) : engine_(seed) {}

  /// A uniform double in [0, 1) from the top 53 bits of one draw.
  double Uniform01() { return static_cast<double>(engine_() >> 11) * 0x1.0p-53; }
  /// A uniform double in [lo, hi).
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform01(); }
  /// A uniform integer in [0, n). Precondition: n > 0.
  int UniformInt(int n) { return static_cast<int>(Uniform01() * n); }
  /// True with probability `p`.
  bool Bernoulli(double p) { return Uniform01() < p; }
  /// A standard normal sample (Box–Muller on two uniforms; the second value is not kept, so
  /// that every call consumes exactly two draws).
  double Normal() {
    const double u = 1.0 - Uniform01();  // (0, 1]: the logarithm stays finite.
    const double v = Uniform01();
    return std::sqrt(-2.0 * std::log(u)) * std::cos(6.283185307179586 * v);
  }
  /// A fresh 64-bit seed for a sub-stream.
  std::uint64_t Seed() { return engine_(); }

 private:
  std::mt19937_64 engine_;
};

/// Mixes `a` and `b` into one seed (splitmix64 of their combination), to derive independent
/// streams (per split, per sequence, per noise set) from one dataset seed.
inline std::uint64_t MixSeed(std::uint64_t a, std::uint64_t b) {
  std::uint64_t z = a + 0x9E3779B97F4A7C15ull * (b + 1);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

}  // namespace toch::replay
