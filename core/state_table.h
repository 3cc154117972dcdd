// The state-table pattern (after MuJoCo's MJDATA_POINTERS X-macro).
//
// Every component lists its mutable state exactly once, as an X-macro of
// (element type, field name, element count expression). The count expression
// may use `cfg`, the component's configuration. From that one list the macro
// MAORL_DECLARE_STATE generates:
//   - a struct with one pointer and one element count per field,
//   - plan_bytes(cfg): the arena bytes the state needs (for `maorl plan`),
//   - allocate(arena, cfg): carves every field from the arena, zeroed, and
//     counts the bytes in the arena's state_table_bytes() (the engine checks
//     that its table list covers them),
//   - visit(v): calls v(name, pointer, count) for each field in order; the
//     snapshot writer, the snapshot reader and the state hash are all driven
//     by visit(), so a field cannot be snapshotted but not hashed, or
//     allocated but not restored.
//
// Example (each line of the #define ends with a backslash continuation):
//   #define MAORL_GRIDWORLD_STATE(X)
//     X(int32_t, agent_x, 1)
//     X(float, q_values, cfg.actions)
//   MAORL_DECLARE_STATE(GridWorldState, GridWorldConfig, MAORL_GRIDWORLD_STATE)
#pragma once

#include <cstdint>
#include <type_traits>

#include "alloc/arena.h"

namespace maorl {

// Element types a state table may hold, with the tag written into snapshots
// so a reader can refuse a field whose type changed.
template <typename T>
constexpr uint8_t state_type_tag() {
  if constexpr (std::is_same_v<T, float>) return 1;
  else if constexpr (std::is_same_v<T, double>) return 2;
  else if constexpr (std::is_same_v<T, int32_t>) return 3;
  else if constexpr (std::is_same_v<T, int64_t>) return 4;
  else if constexpr (std::is_same_v<T, uint64_t>) return 5;
  else if constexpr (std::is_same_v<T, uint8_t>) return 6;
  else if constexpr (std::is_same_v<T, uint32_t>) return 7;
  else static_assert(sizeof(T) == 0, "unsupported state field type");
}

}  // namespace maorl

#define MAORL_STATE_FIELD_DECL(type, name, count) \
  type* name = nullptr;                           \
  int64_t name##_count = 0;
#define MAORL_STATE_FIELD_PLAN(type, name, count) \
  bytes += ::maorl::align_up((int64_t)sizeof(type) * (int64_t)(count), ::maorl::kArenaAlignment);
#define MAORL_STATE_FIELD_ALLOC(type, name, count) \
  name##_count = (int64_t)(count);                 \
  MAORL_TRY(arena.allocate(name##_count, &name));
#define MAORL_STATE_FIELD_VISIT(type, name, count) visitor(#name, name, name##_count);

#define MAORL_DECLARE_STATE(StructName, ConfigType, FIELDS)                           \
  struct StructName {                                                                 \
    FIELDS(MAORL_STATE_FIELD_DECL)                                                    \
    static constexpr const char* kSectionName = #StructName;                          \
    static int64_t plan_bytes([[maybe_unused]] const ConfigType& cfg) {               \
      int64_t bytes = 0;                                                              \
      FIELDS(MAORL_STATE_FIELD_PLAN)                                                  \
      return bytes;                                                                   \
    }                                                                                 \
    ::maorl::Status allocate(::maorl::Arena& arena, [[maybe_unused]] const ConfigType& cfg) { \
      FIELDS(MAORL_STATE_FIELD_ALLOC)                                                 \
      arena.note_state_table_bytes(plan_bytes(cfg));                                  \
      return ::maorl::Status::ok();                                                   \
    }                                                                                 \
    template <typename Visitor>                                                       \
    void visit(Visitor&& visitor) {                                                   \
      FIELDS(MAORL_STATE_FIELD_VISIT)                                                 \
    }                                                                                 \
    template <typename Visitor>                                                       \
    void visit(Visitor&& visitor) const {                                             \
      FIELDS(MAORL_STATE_FIELD_VISIT)                                                 \
    }                                                                                 \
  };
