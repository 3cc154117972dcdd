// 64-bit hashing (xxHash, from Debian's libxxhash): the state hash that golden
// regression tests pin, the per-section snapshot checksums, and stream names.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>

namespace maorl {

uint64_t hash_bytes(const void* data, size_t size, uint64_t seed = 0);
inline uint64_t hash_string(const char* text) { return hash_bytes(text, std::strlen(text)); }

// Streaming hasher with fixed storage (no heap): wraps XXH3-64.
class Hasher {
 public:
  Hasher();
  void update(const void* data, size_t size);
  template <typename T>
  void update_value(const T& value) {
    update(&value, sizeof(T));
  }
  uint64_t digest() const;

 private:
  // Storage for XXH3_state_t, which must be 64-byte aligned. The size is
  // checked against sizeof(XXH3_state_t) in hash.cpp.
  alignas(64) unsigned char state_[640];
};

}  // namespace maorl
