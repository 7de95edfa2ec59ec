// Random numbers for the scene generator, identical on every platform and
// compiler: std::normal_distribution and friends are implementation-defined,
// so keylift draws its own from xoshiro256** bits. Each frame gets its own
// stream from (dataset seed, frame index), which makes a dataset the same
// bytes whatever the number of threads generating it.
//
// Example:
//   keylift::synth::Rng rng(keylift::synth::FrameSeed(seed, frame_index));
//   double z = rng.Uniform(5.0, 60.0);
#pragma once

#include <cmath>
#include <cstdint>
#include <vector>

namespace keylift::synth {

// SplitMix64 step: a well-mixed 64-bit hash of x.
inline uint64_t SplitMix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ULL;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
  return x ^ (x >> 31);
}

// Seed of frame `frame_index` in a dataset generated with `seed`.
inline uint64_t FrameSeed(uint64_t seed, uint64_t frame_index) {
  return SplitMix64(SplitMix64(seed) ^ (frame_index * 0xD1B54A32D192ED03ULL));
}

class Rng {
 public:
  explicit Rng(uint64_t seed) {
    uint64_t s = seed;
    for (uint64_t& word : state_) {
      s = SplitMix64(s);
      word = s;
    }
  }

  uint64_t Next() {
    const uint64_t result = Rotl(state_[1] * 5, 7) * 9;
    const uint64_t t = state_[1] << 17;
    state_[2] ^= state_[0];
    state_[3] ^= state_[1];
    state_[1] ^= state_[2];
    state_[0] ^= state_[3];
    state_[2] ^= t;
    state_[3] = Rotl(state_[3], 45);
    return result;
  }

  // Uniform in [0, 1), 53 random bits.
  double Uniform() { return static_cast<double>(Next() >> 11) * 0x1.0p-53; }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  // Uniform integer in [lo, hi] (inclusive); lo <= hi.
  int UniformInt(int lo, int hi) {
    const uint64_t span = static_cast<uint64_t>(hi - lo) + 1;
    return lo + static_cast<int>(Next() % span);
  }
  bool Bernoulli(double p) { return Uniform() < p; }
  // Standard normal by Box-Muller (both halves are not cached: simpler state).
  double Normal() {
    const double u1 = 1.0 - Uniform();  // (0, 1]
    const double u2 = Uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
  }
  double Normal(double mean, double sigma) { return mean + sigma * Normal(); }
  // Index drawn with probability weights[i] / sum(weights); weights >= 0 with a
  // positive sum.
  int Categorical(const std::vector<double>& weights) {
    double total = 0.0;
    for (double w : weights) total += w;
    double r = Uniform() * total;
    for (size_t i = 0; i < weights.size(); ++i) {
      if (r < weights[i]) return static_cast<int>(i);
      r -= weights[i];
    }
    // Rounding left r >= 0 after the last bin: return the last positive one.
    for (size_t i = weights.size(); i-- > 0;) {
      if (weights[i] > 0.0) return static_cast<int>(i);
    }
    return 0;
  }

 private:
  static uint64_t Rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  uint64_t state_[4];
};

}  // namespace keylift::synth
