#include "core/hash.h"

#define XXH_STATIC_LINKING_ONLY
#include <xxhash.h>

namespace maorl {

static_assert(sizeof(XXH3_state_t) <= 640, "Hasher storage too small for XXH3_state_t");
static_assert(alignof(XXH3_state_t) <= 64, "Hasher storage under-aligned for XXH3_state_t");

uint64_t hash_bytes(const void* data, size_t size, uint64_t seed) {
  return XXH3_64bits_withSeed(data, size, seed);
}

Hasher::Hasher() {
  XXH3_state_t* state = reinterpret_cast<XXH3_state_t*>(state_);
  XXH3_INITSTATE(state);
  XXH3_64bits_reset(state);
}

void Hasher::update(const void* data, size_t size) {
  XXH3_64bits_update(reinterpret_cast<XXH3_state_t*>(state_), data, size);
}

uint64_t Hasher::digest() const { return XXH3_64bits_digest(reinterpret_cast<const XXH3_state_t*>(state_)); }

}  // namespace maorl
