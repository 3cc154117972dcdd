// GridWorld layouts (docs/decisions.md D1, report Appendix C): a 21 x 21 grid of cells,
// the agent's start cell and the goal cell. A layout is constant data: the
// two built-in maps v0 and v1, or any map in the same text format, so users
// can add their own without recompiling.
//
// Text format, one row per line, rows y = 0..20 top to bottom, columns
// x = 0..20 left to right:
//   '#' wall, 'L' lava, 'G' goal (exactly one), 'S' start (exactly one, a
//   floor cell), '.' floor. The outer ring must be wall.
#pragma once

#include <cstddef>
#include <cstdint>

#include "core/status.h"

namespace maorl {

enum class Cell : uint8_t { Floor = 0, Wall = 1, Lava = 2, Goal = 3 };

inline constexpr int kGridSize = 21;
inline constexpr int kGridCells = kGridSize * kGridSize;
// Bytes format_layout needs: 21 rows of 21 characters and a newline, and the
// terminating zero.
inline constexpr size_t kLayoutTextCapacity = (size_t)kGridSize * (kGridSize + 1) + 1;

inline constexpr int32_t cell_index(int32_t x, int32_t y) { return y * kGridSize + x; }

struct Layout {
  Cell cells[kGridCells];  // row-major, index cell_index(x, y); the start cell is Floor
  int32_t start_x, start_y;
  int32_t goal_x, goal_y;
  char name[64];  // "v0", "v1", or the map file's name without directory and extension

  Cell at(int32_t x, int32_t y) const { return cells[cell_index(x, y)]; }
};

// The built-in maps of docs/decisions.md D1: "v0" and "v1".
Status builtin_layout(const char* name, Layout* out);

// Parses a text map. Every error names `source_name` and the line and
// column of the offending character, e.g.
//   "map 'rooms.txt', line 4, column 9: unknown character 'x' ..."
Status parse_layout(const char* text, size_t length, const char* source_name, Layout* out);

// Checks the invariants the dynamics rely on (closed border, exactly the
// recorded start on floor and goal on goal). parse_layout calls it; code that
// builds a Layout by hand should too.
Status validate_layout(const Layout& layout);

// A built-in name ("v0", "v1") or the path of a text-map file.
Status load_layout(const char* name_or_path, Layout* out);

// Writes the map in the text format above ('S' marks the start) into `out`,
// which must hold at least kLayoutTextCapacity bytes.
void format_layout(const Layout& layout, char* out, size_t capacity);

// Number of floor cells (the start cell included); these are the cells
// the offline dataset starts transitions from.
int32_t floor_cell_count(const Layout& layout);

}  // namespace maorl
