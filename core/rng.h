// Deterministic random numbers.
//
// Algorithm: xoshiro256** 1.0 (Blackman and Vigna, 2018), seeded by running
// SplitMix64 (Steele, Lea and Flood, 2014; Vigna's reference code) from a
// 64-bit stream seed, exactly as the xoshiro authors recommend.
//
// Named streams: every consumer of randomness (the start direction of the
// training environment, the evaluation environment, epsilon-greedy, the
// minibatch sampler, network initialisation, ...) owns its own generator,
// seeded from stream_seed(run_seed, "name") = SplitMix64 finaliser of
// (run_seed XOR XXH64(name)). Adding a new stream therefore never shifts the
// numbers another stream produces.
//
// No std:: distributions are used anywhere: their output is implementation
// defined. Integers in [0, n) use Lemire's multiply-shift with rejection
// (unbiased); floats use the top bits of one 64-bit output.
#pragma once

#include <cstdint>

namespace maorl {

uint64_t splitmix64_next(uint64_t* state);
uint64_t stream_seed(uint64_t run_seed, const char* stream_name);

struct Rng {
  uint64_t s[4];

  // Seeds the four state words from SplitMix64 started at `seed`.
  static Rng from_seed(uint64_t seed);
  static Rng from_stream(uint64_t run_seed, const char* stream_name) {
    return from_seed(stream_seed(run_seed, stream_name));
  }

  uint64_t next_u64();
  // Uniform integer in [0, bound), bound > 0, unbiased.
  uint64_t uniform_u64(uint64_t bound);
  int32_t uniform_int(int32_t bound) { return (int32_t)uniform_u64((uint64_t)bound); }
  // Uniform in [0, 1) with 24 (float) or 53 (double) random bits.
  float uniform_float();
  double uniform_double();
  // Standard normal by the Box-Muller transform (two uniforms per draw; the
  // second value is discarded so the stream position is simple to reason
  // about and to snapshot).
  double normal();
};

}  // namespace maorl
