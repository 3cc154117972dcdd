#include "core/rng.h"

#include <cmath>

#include "core/hash.h"

namespace maorl {

uint64_t splitmix64_next(uint64_t* state) {
  uint64_t z = (*state += 0x9e3779b97f4a7c15ULL);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

uint64_t stream_seed(uint64_t run_seed, const char* stream_name) {
  uint64_t mixed = run_seed ^ hash_string(stream_name);
  return splitmix64_next(&mixed);
}

Rng Rng::from_seed(uint64_t seed) {
  Rng rng;
  uint64_t sm = seed;
  for (uint64_t& word : rng.s) word = splitmix64_next(&sm);
  return rng;
}

static inline uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

uint64_t Rng::next_u64() {
  const uint64_t result = rotl(s[1] * 5, 7) * 9;
  const uint64_t t = s[1] << 17;
  s[2] ^= s[0];
  s[3] ^= s[1];
  s[1] ^= s[2];
  s[0] ^= s[3];
  s[2] ^= t;
  s[3] = rotl(s[3], 45);
  return result;
}

uint64_t Rng::uniform_u64(uint64_t bound) {
  // Lemire (2019), "Fast random integer generation in an interval".
  __uint128_t m = (__uint128_t)next_u64() * bound;
  uint64_t low = (uint64_t)m;
  if (low < bound) {
    const uint64_t threshold = (0 - bound) % bound;
    while (low < threshold) {
      m = (__uint128_t)next_u64() * bound;
      low = (uint64_t)m;
    }
  }
  return (uint64_t)(m >> 64);
}

float Rng::uniform_float() { return (float)(next_u64() >> 40) * 0x1.0p-24f; }

double Rng::uniform_double() { return (double)(next_u64() >> 11) * 0x1.0p-53; }

double Rng::normal() {
  // 1 - u keeps the logarithm's argument in (0, 1].
  const double u1 = 1.0 - uniform_double();
  const double u2 = uniform_double();
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
}

}  // namespace maorl
