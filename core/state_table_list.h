// One list of an engine's state tables (docs/decisions.md D48).
//
// Each state table (core/state_table.h) is a distinct type, so a list of them
// holds type-erased references: the table, the name of its snapshot section,
// and the three operations instantiated for its type. The state hash, the
// snapshot writer (with its section count), the snapshot reader and the
// coverage check all walk the same list, so a table cannot be written but not
// hashed, hashed but not restored, or counted by hand.
#pragma once

#include <cstdint>
#include <type_traits>

#include "core/hash.h"
#include "core/snapshot.h"
#include "core/status.h"

namespace maorl {

struct StateTableRef {
  const char* section = nullptr;
  const void* table = nullptr;
  void* mutable_table = nullptr;  // null when the list was built from a const engine
  void (*hash)(const void* table, Hasher& hasher, const char* section) = nullptr;
  Status (*write)(const void* table, SnapshotWriter& writer, const char* section) = nullptr;
  Status (*read)(void* table, const SnapshotReader& reader, const char* section) = nullptr;
  // Arena bytes of the table's fields, as allocate() counted them.
  int64_t (*arena_bytes)(const void* table) = nullptr;
  // Calls fn(context, field name, data, bytes) for each field in order
  // (tests and tools that inspect a table without knowing its type).
  using FieldFn = void (*)(void* context, const char* field, const void* data, int64_t bytes);
  void (*fields)(const void* table, FieldFn fn, void* context) = nullptr;
};

template <typename State>
int64_t state_table_arena_bytes(const State& state) {
  int64_t bytes = 0;
  state.visit([&](const char*, const auto* data, int64_t count) {
    using T = std::remove_cv_t<std::remove_pointer_t<decltype(data)>>;
    bytes += align_up((int64_t)sizeof(T) * count, kArenaAlignment);
  });
  return bytes;
}

template <typename State>
StateTableRef state_table_ref(const State& state, State* mutable_state, const char* section) {
  StateTableRef ref;
  ref.section = section;
  ref.table = &state;
  ref.mutable_table = mutable_state;
  ref.hash = [](const void* t, Hasher& h, const char* s) { hash_state(h, *static_cast<const State*>(t), s); };
  ref.write = [](const void* t, SnapshotWriter& w, const char* s) { return write_state_section(w, *static_cast<const State*>(t), s); };
  ref.read = [](void* t, const SnapshotReader& r, const char* s) { return read_state_section(r, *static_cast<State*>(t), s); };
  ref.arena_bytes = [](const void* t) { return state_table_arena_bytes(*static_cast<const State*>(t)); };
  ref.fields = [](const void* t, StateTableRef::FieldFn fn, void* context) {
    static_cast<const State*>(t)->visit([&](const char* name, const auto* data, int64_t count) {
      fn(context, name, data, count * (int64_t)sizeof(*data));
    });
  };
  return ref;
}

// A fixed-capacity list (no allocation); the order is the order of the
// state hash and of the snapshot's sections. A list built from a const
// engine can hash and write; one built from a mutable engine can also read.
struct StateTableList {
  static constexpr int kCapacity = 24;
  StateTableRef items[kCapacity];
  int count = 0;

  template <typename State>
  void add(State& state, const char* section = std::remove_const_t<State>::kSectionName) {
    using Table = std::remove_const_t<State>;
    MAORL_ASSERT(count < kCapacity);
    Table* mutable_state = nullptr;
    if constexpr (!std::is_const_v<State>) mutable_state = &state;
    items[count++] = state_table_ref<Table>(state, mutable_state, section);
  }
};

inline void hash_state_tables(const StateTableList& list, Hasher& hasher) {
  for (int i = 0; i < list.count; ++i) list.items[i].hash(list.items[i].table, hasher, list.items[i].section);
}

inline Status write_state_tables(const StateTableList& list, SnapshotWriter& writer) {
  for (int i = 0; i < list.count; ++i) MAORL_TRY(list.items[i].write(list.items[i].table, writer, list.items[i].section));
  return Status::ok();
}

inline Status read_state_tables(const StateTableList& list, const SnapshotReader& reader) {
  for (int i = 0; i < list.count; ++i) {
    MAORL_ASSERT(list.items[i].mutable_table != nullptr);
    MAORL_TRY(list.items[i].read(list.items[i].mutable_table, reader, list.items[i].section));
  }
  return Status::ok();
}

inline int64_t state_tables_arena_bytes(const StateTableList& list) {
  int64_t bytes = 0;
  for (int i = 0; i < list.count; ++i) bytes += list.items[i].arena_bytes(list.items[i].table);
  return bytes;
}

}  // namespace maorl
