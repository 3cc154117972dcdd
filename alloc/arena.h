// Fixed-budget arenas. Every engine buffer is carved from an arena at init;
// after init nothing allocates. A scratch frame (mark / rewind) hands out
// per-step temporaries from the same arena and gives them back in LIFO order,
// the way MuJoCo's mj_markStack / mj_freeStack do.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <new>
#include <span>
#include <type_traits>

#include "core/status.h"

namespace maorl {

inline constexpr int64_t kArenaAlignment = 64;  // one cache line; enough for AVX-512 loads

inline constexpr int64_t align_up(int64_t bytes, int64_t alignment) {
  return (bytes + alignment - 1) / alignment * alignment;
}

class Arena {
 public:
  Arena() = default;
  ~Arena();
  Arena(const Arena&) = delete;
  Arena& operator=(const Arena&) = delete;

  // Reserves the whole budget in one block. The name appears in every
  // out-of-budget message so a user knows which component to resize.
  Status init(const char* name, int64_t budget_bytes);

  // Returns `count` zero-initialised elements of T aligned to kArenaAlignment,
  // or an error naming the arena, the request and what is left.
  template <typename T>
  Status allocate(int64_t count, T** out) {
    static_assert(std::is_trivially_copyable_v<T>, "arena memory holds plain data only");
    *out = nullptr;
    if (count < 0) return Status::error("arena '%s': negative element count %lld", name_, (long long)count);
    void* raw = nullptr;
    MAORL_TRY(allocate_bytes(count * (int64_t)sizeof(T), &raw));
    *out = static_cast<T*>(raw);
    return Status::ok();
  }

  template <typename T>
  Status allocate_span(int64_t count, std::span<T>* out) {
    T* data = nullptr;
    MAORL_TRY(allocate(count, &data));
    *out = std::span<T>(data, (size_t)count);
    return Status::ok();
  }

  Status allocate_bytes(int64_t bytes, void** out);

  // Scratch frames: everything allocated after mark() is released by rewind().
  int64_t mark() const { return used_bytes_; }
  void rewind(int64_t mark);

  const char* name() const { return name_; }
  int64_t used_bytes() const { return used_bytes_; }
  int64_t budget_bytes() const { return budget_bytes_; }
  int64_t peak_bytes() const { return peak_bytes_; }
  // Plan by dry run (docs/architecture.md): an arena sized from its plan
  // has peaked at exactly its budget once its owner is initialised; less
  // means the plan over-counts, a programmer error its owners assert on.
  bool peak_is_budget() const { return align_up(peak_bytes_, kArenaAlignment) == budget_bytes_; }

  // Bytes carved by state tables (core/state_table.h allocate()), so the
  // engine can check that its one list of tables covers everything it
  // allocated as state (harness/engine/engine.cpp, docs/decisions.md D48).
  void note_state_table_bytes(int64_t bytes) { state_table_bytes_ += bytes; }
  int64_t state_table_bytes() const { return state_table_bytes_; }

 private:
  char name_[64] = "unnamed";
  unsigned char* base_ = nullptr;
  int64_t budget_bytes_ = 0;
  int64_t used_bytes_ = 0;
  int64_t peak_bytes_ = 0;
  int64_t state_table_bytes_ = 0;
};

// Plan or allocate from one list: counts the padded bytes of the request
// into *bytes and, when `arena` is not null, carves it. A component that
// lists its buffers once through carve() and calls that list with a null
// arena for its plan cannot plan and allocate differently (after
// models/sngp.cpp carve_workspace; docs/decisions.md D48).
template <typename T>
Status carve(Arena* arena, int64_t count, T** out, int64_t* bytes) {
  *bytes += align_up((int64_t)sizeof(T) * count, kArenaAlignment);
  if (arena == nullptr) return Status::ok();
  return arena->allocate(count, out);
}

// RAII scratch frame for per-step temporaries.
class ScratchFrame {
 public:
  explicit ScratchFrame(Arena& arena) : arena_(arena), mark_(arena.mark()) {}
  ~ScratchFrame() { arena_.rewind(mark_); }
  ScratchFrame(const ScratchFrame&) = delete;
  ScratchFrame& operator=(const ScratchFrame&) = delete;

 private:
  Arena& arena_;
  int64_t mark_;
};

// A memory plan: what each component will ask for, computed from the
// configuration before anything is allocated (`maorl plan` prints it).
struct MemoryPlanEntry {
  char component[48];
  int64_t bytes;
};

class MemoryPlan {
 public:
  static constexpr int kMaxEntries = 32;
  void add(const char* component, int64_t bytes);
  int count() const { return count_; }
  const MemoryPlanEntry& entry(int i) const { return entries_[i]; }
  int64_t bytes_for(const char* component) const;
  int64_t total_bytes() const;

 private:
  MemoryPlanEntry entries_[kMaxEntries] = {};
  int count_ = 0;
};

}  // namespace maorl
