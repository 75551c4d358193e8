#pragma once
/// \file sim/random.hpp
/// Seeded, reproducible random numbers for the plant simulator (PSD noise, strut-force
/// disturbance).
///
/// Why not <random>: std::normal_distribution's output is implementation-defined, so the same
/// seed would give different experiment figures with another standard library. These generators
/// are fully specified here (xoshiro256** seeded through SplitMix64, Marsaglia's polar method),
/// so a seed reproduces the same sequence everywhere. Both are fixed-size, noexcept and never
/// allocate.

#include <cmath>
#include <cstdint>

namespace primap {
namespace detail {

/// SplitMix64 step (Steele, Lea, Flood 2014): turns any 64-bit value into a well-mixed one.
/// Used only to expand a user seed into the xoshiro state.
constexpr std::uint64_t splitmix64(std::uint64_t& state) noexcept {
  state += 0x9E3779B97F4A7C15ULL;
  std::uint64_t z = state;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

/// xoshiro256** 1.0 (Blackman, Vigna 2018): 256-bit state, period 2^256 - 1.
/// Invariant: the state is never all zero (SplitMix64 output of four consecutive values cannot
/// be all zero).
class Xoshiro256 {
 public:
  /// Seeds from (seed, stream): different streams of one seed give unrelated sequences, so one
  /// user seed can drive several noise sources independently.
  explicit Xoshiro256(std::uint64_t seed = 0, std::uint64_t stream = 0) noexcept {
    std::uint64_t sm = seed ^ (stream * 0xD1B54A32D192ED03ULL);
    for (std::uint64_t& w : s_) w = splitmix64(sm);
  }

  /// Next 64 random bits.
  std::uint64_t next() noexcept {
    const std::uint64_t result = rotl(s_[1] * 5, 7) * 9;
    const std::uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = rotl(s_[3], 45);
    return result;
  }

  /// Uniform double in [0, 1) with 53 random bits.
  double uniform() noexcept { return static_cast<double>(next() >> 11) * 0x1.0p-53; }

 private:
  static constexpr std::uint64_t rotl(std::uint64_t x, int k) noexcept {
    return (x << k) | (x >> (64 - k));
  }
  std::uint64_t s_[4]{};
};

/// Standard normal deviates N(0, 1) by Marsaglia's polar method (exact, no tables). Each
/// accepted pair gives two deviates; the second is kept for the next call. The rejection loop
/// accepts with probability pi/4 per try, so it needs 1.27 tries on average.
class NormalSource {
 public:
  explicit NormalSource(std::uint64_t seed = 0, std::uint64_t stream = 0) noexcept
      : rng_(seed, stream) {}

  /// Next N(0, 1) deviate.
  double next() noexcept {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    double u = 0.0, v = 0.0, s = 0.0;
    do {
      u = 2.0 * rng_.uniform() - 1.0;
      v = 2.0 * rng_.uniform() - 1.0;
      s = u * u + v * v;
    } while (s >= 1.0 || s == 0.0);
    const double f = std::sqrt(-2.0 * std::log(s) / s);
    spare_ = v * f;
    has_spare_ = true;
    return u * f;
  }

 private:
  Xoshiro256 rng_;
  double spare_ = 0.0;
  bool has_spare_ = false;
};

}  // namespace detail
}  // namespace primap
