#include "env/layout.h"

#include <cerrno>
#include <cstdio>
#include <cstring>

namespace maorl {
namespace {

// The two maps of docs/decisions.md D1, in the same text format a user's map file uses,
// so the built-in maps go through exactly the parser and checks a file does.
constexpr const char kLayoutV0[] =
    "#####################\n"
    "#...................#\n"
    "#......S............#\n"
    "#...................#\n"
    "#...................#\n"
    "#...................#\n"
    "#...................#\n"
    "#...................#\n"
    "#...................#\n"
    "#LLLLLLLLL..........#\n"
    "#LLLLLLLLL..........#\n"
    "#LLLLLLLLL..........#\n"
    "#...................#\n"
    "#...................#\n"
    "#...................#\n"
    "#...................#\n"
    "#...................#\n"
    "#..G................#\n"
    "#...................#\n"
    "#...................#\n"
    "#####################\n";

constexpr const char kLayoutV1[] =
    "#####################\n"
    "#L..................#\n"
    "#LL.............L...#\n"
    "#LL....S.........L..#\n"
    "#..L..............L.#\n"
    "#..................L#\n"
    "#...................#\n"
    "#...................#\n"
    "#...................#\n"
    "#...................#\n"
    "#.........L.........#\n"
    "#...LL..............#\n"
    "#..LLLL.............#\n"
    "#.LLLLLL............#\n"
    "#..LL...............#\n"
    "#...L...........G...#\n"
    "#...L...............#\n"
    "#...L.........L....L#\n"
    "#...L.............LL#\n"
    "#...L............LLL#\n"
    "#####################\n";

// Map files are tiny (21 rows of 21 characters); anything much larger is not
// a map and is refused before it is read.
constexpr size_t kMapFileBytesMax = 16384;

char cell_char(Cell cell) {
  switch (cell) {
    case Cell::Floor: return '.';
    case Cell::Wall: return '#';
    case Cell::Lava: return 'L';
    case Cell::Goal: return 'G';
  }
  return '?';
}

bool is_border(int32_t x, int32_t y) {
  return x == 0 || y == 0 || x == kGridSize - 1 || y == kGridSize - 1;
}

bool is_blank(const char* line, size_t length) {
  for (size_t i = 0; i < length; ++i) {
    if (line[i] != ' ' && line[i] != '\t' && line[i] != '\r') return false;
  }
  return true;
}

// The layout name of a map file: its file name without directory and
// extension ("maps/rooms.txt" -> "rooms").
void name_from_path(const char* path, char* out, size_t capacity) {
  const char* base = std::strrchr(path, '/');
  base = base ? base + 1 : path;
  size_t length = std::strlen(base);
  const char* dot = std::strrchr(base, '.');
  if (dot && dot != base) length = (size_t)(dot - base);
  if (length >= capacity) length = capacity - 1;
  std::memcpy(out, base, length);
  out[length] = '\0';
}

}  // namespace

Status validate_layout(const Layout& layout) {
  for (int32_t y = 0; y < kGridSize; ++y) {
    for (int32_t x = 0; x < kGridSize; ++x) {
      if (is_border(x, y) && layout.at(x, y) != Cell::Wall) {
        return Status::error("map '%s', line %d, column %d: border cell is '%c', but the outer ring must be wall '#'",
                             layout.name, y + 1, x + 1, cell_char(layout.at(x, y)));
      }
    }
  }
  const bool start_inside = layout.start_x > 0 && layout.start_x < kGridSize - 1 && layout.start_y > 0 &&
                            layout.start_y < kGridSize - 1;
  if (!start_inside) {
    return Status::error("map '%s': start (%d, %d) is not inside the walls", layout.name, layout.start_x,
                         layout.start_y);
  }
  const Cell start_cell = layout.at(layout.start_x, layout.start_y);
  if (start_cell != Cell::Floor) {
    return Status::error("map '%s', line %d, column %d: the start cell is '%c', but it must be a floor cell",
                         layout.name, layout.start_y + 1, layout.start_x + 1, cell_char(start_cell));
  }
  int32_t goal_count = 0;
  for (int32_t i = 0; i < kGridCells; ++i) goal_count += layout.cells[i] == Cell::Goal;
  const bool goal_inside = layout.goal_x > 0 && layout.goal_x < kGridSize - 1 && layout.goal_y > 0 &&
                           layout.goal_y < kGridSize - 1;
  if (goal_count != 1 || !goal_inside || layout.at(layout.goal_x, layout.goal_y) != Cell::Goal) {
    return Status::error("map '%s': expected exactly one goal cell 'G' at the recorded goal (%d, %d), found %d goal cells",
                         layout.name, layout.goal_x, layout.goal_y, goal_count);
  }
  return Status::ok();
}

namespace {

// What parse_layout has read so far, for its messages.
struct LayoutReader {
  const char* source_name;
  Layout layout;
  bool start_seen = false;
  bool goal_seen = false;
  int32_t row = 0;  // rows of the map read so far
  int line_number = 0;
};

// One character of a map row at (x, r.row): the cell it stands for, and
// the second-goal / second-start / unknown-character refusals.
Status read_layout_cell(LayoutReader& r, int32_t x, char symbol, Cell* cell) {
  Layout& layout = r.layout;
  switch (symbol) {
    case '.': *cell = Cell::Floor; return Status::ok();
    case '#': *cell = Cell::Wall; return Status::ok();
    case 'L': *cell = Cell::Lava; return Status::ok();
    case 'G':
      if (r.goal_seen) {
        return Status::error("map '%s', line %d, column %d: a second goal 'G' (the first is at line %d, column %d)",
                             r.source_name, r.line_number, x + 1, layout.goal_y + 1, layout.goal_x + 1);
      }
      r.goal_seen = true;
      layout.goal_x = x;
      layout.goal_y = r.row;
      *cell = Cell::Goal;
      return Status::ok();
    case 'S':
      if (r.start_seen) {
        return Status::error("map '%s', line %d, column %d: a second start 'S' (the first is at line %d, column %d)",
                             r.source_name, r.line_number, x + 1, layout.start_y + 1, layout.start_x + 1);
      }
      r.start_seen = true;
      layout.start_x = x;
      layout.start_y = r.row;
      *cell = Cell::Floor;  // the start is a floor cell marked 'S'
      return Status::ok();
    default: {
      const unsigned char c = (unsigned char)symbol;
      if (c >= 0x20 && c < 0x7f) {
        return Status::error("map '%s', line %d, column %d: unknown character '%c' (expected one of # L G S .)",
                             r.source_name, r.line_number, x + 1, c);
      }
      return Status::error("map '%s', line %d, column %d: unknown character with byte value %u (expected one of # L G S .)",
                           r.source_name, r.line_number, x + 1, (unsigned)c);
    }
  }
}

// One line of the file that is a map row (line_length without the newline).
Status read_layout_row(LayoutReader& r, const char* line, size_t line_length) {
  if (line_length != (size_t)kGridSize) {
    const int column = line_length < (size_t)kGridSize ? (int)line_length + 1 : kGridSize + 1;
    return Status::error("map '%s', line %d, column %d: the row has %zu characters, expected %d", r.source_name,
                         r.line_number, column, line_length, kGridSize);
  }
  for (int32_t x = 0; x < kGridSize; ++x) {
    Cell cell = Cell::Wall;  // set by read_layout_cell on success
    MAORL_TRY(read_layout_cell(r, x, line[x], &cell));
    r.layout.cells[cell_index(x, r.row)] = cell;
    // The border is checked while the line number is known, so the
    // message points at the character in the file.
    if (is_border(x, r.row) && line[x] != '#') {
      return Status::error("map '%s', line %d, column %d: border cell is '%c', but the outer ring must be wall '#'",
                           r.source_name, r.line_number, x + 1, line[x]);
    }
  }
  ++r.row;
  return Status::ok();
}

}  // namespace

Status parse_layout(const char* text, size_t length, const char* source_name, Layout* out) {
  LayoutReader r;
  r.source_name = source_name;
  std::memset(&r.layout, 0, sizeof(r.layout));
  std::snprintf(r.layout.name, sizeof(r.layout.name), "%s", source_name);
  size_t position = 0;
  while (position < length) {
    const char* line = text + position;
    const char* newline = static_cast<const char*>(std::memchr(line, '\n', length - position));
    size_t line_length = newline ? (size_t)(newline - line) : length - position;
    position += line_length + (newline ? 1 : 0);
    ++r.line_number;
    // Maps written on Windows end their lines with "\r\n".
    if (line_length > 0 && line[line_length - 1] == '\r') --line_length;
    if (r.row == kGridSize) {
      if (is_blank(line, line_length)) continue;  // trailing blank lines are harmless
      return Status::error("map '%s', line %d, column 1: the map has more than %d rows", source_name, r.line_number,
                           kGridSize);
    }
    MAORL_TRY(read_layout_row(r, line, line_length));
  }
  if (r.row < kGridSize) {
    return Status::error("map '%s', line %d, column 1: the map ends after %d rows, expected %d", source_name,
                         r.line_number + 1, r.row, kGridSize);
  }
  if (!r.start_seen) return Status::error("map '%s': no start 'S' in lines 1 to %d", source_name, kGridSize);
  if (!r.goal_seen) return Status::error("map '%s': no goal 'G' in lines 1 to %d", source_name, kGridSize);
  MAORL_TRY(validate_layout(r.layout));
  *out = r.layout;
  return Status::ok();
}

Status builtin_layout(const char* name, Layout* out) {
  if (std::strcmp(name, "v0") == 0) return parse_layout(kLayoutV0, sizeof(kLayoutV0) - 1, "v0", out);
  if (std::strcmp(name, "v1") == 0) return parse_layout(kLayoutV1, sizeof(kLayoutV1) - 1, "v1", out);
  return Status::error("unknown built-in layout '%s' (built-in layouts are v0 and v1)", name);
}

Status load_layout(const char* name_or_path, Layout* out) {
  if (std::strcmp(name_or_path, "v0") == 0 || std::strcmp(name_or_path, "v1") == 0) {
    return builtin_layout(name_or_path, out);
  }
  std::FILE* file = std::fopen(name_or_path, "rb");
  if (!file) {
    return Status::error("cannot open map file '%s': %s (built-in layouts are v0 and v1)", name_or_path,
                         std::strerror(errno));
  }
  char text[kMapFileBytesMax + 1];
  const size_t length = std::fread(text, 1, sizeof(text), file);
  const bool read_failed = std::ferror(file) != 0;
  std::fclose(file);
  if (read_failed) return Status::error("cannot read map file '%s'", name_or_path);
  if (length > kMapFileBytesMax) {
    return Status::error("map file '%s' is larger than %zu bytes; a map is %d rows of %d characters", name_or_path,
                         kMapFileBytesMax, kGridSize, kGridSize);
  }
  char name[64];
  name_from_path(name_or_path, name, sizeof(name));
  MAORL_TRY(parse_layout(text, length, name_or_path, out));
  // Errors name the file as given; the layout itself carries the short name.
  std::snprintf(out->name, sizeof(out->name), "%s", name);
  return Status::ok();
}

void format_layout(const Layout& layout, char* out, size_t capacity) {
  MAORL_ASSERT(capacity >= kLayoutTextCapacity);
  size_t position = 0;
  for (int32_t y = 0; y < kGridSize; ++y) {
    for (int32_t x = 0; x < kGridSize; ++x) {
      const bool is_start = x == layout.start_x && y == layout.start_y;
      out[position++] = is_start ? 'S' : cell_char(layout.at(x, y));
    }
    out[position++] = '\n';
  }
  out[position] = '\0';
}

int32_t floor_cell_count(const Layout& layout) {
  int32_t count = 0;
  for (int32_t i = 0; i < kGridCells; ++i) count += layout.cells[i] == Cell::Floor;
  return count;
}

}  // namespace maorl
