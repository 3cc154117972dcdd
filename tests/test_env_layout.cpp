// Layouts: the built-in maps are exactly docs/decisions.md D1's, and every kind of
// malformed map is refused with the line and column of the problem.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <cstdio>
#include <cstring>
#include <string>

#include "env/layout.h"

namespace maorl {
namespace {

// The maps of docs/decisions.md D1 (its appendix), copied character for character.
const char* const kSpecV0 =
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
const char* const kSpecV1 =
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

int count_cells(const Layout& layout, Cell kind) {
  int count = 0;
  for (int i = 0; i < kGridCells; ++i) count += layout.cells[i] == kind;
  return count;
}

// Parses `text` and expects an error containing every fragment.
void expect_refused(const std::string& text, const char* fragment_a, const char* fragment_b = nullptr) {
  Layout layout;
  const Status status = parse_layout(text.data(), text.size(), "test.map", &layout);
  ASSERT_FALSE(status.is_ok()) << "accepted:\n" << text;
  EXPECT_NE(std::strstr(status.message(), fragment_a), nullptr) << status.message();
  if (fragment_b) {
    EXPECT_NE(std::strstr(status.message(), fragment_b), nullptr) << status.message();
  }
  EXPECT_NE(std::strstr(status.message(), "test.map"), nullptr) << status.message();
}

// Replaces the character at (line, column), both 1-based, of a map text.
std::string with_char(const char* map, int line, int column, char c) {
  std::string text(map);
  text[(size_t)(line - 1) * 22 + (size_t)(column - 1)] = c;
  return text;
}

TEST(Layout, V0MatchesSpec) {
  Layout layout;
  ASSERT_TRUE(builtin_layout("v0", &layout).is_ok());
  EXPECT_STREQ(layout.name, "v0");
  EXPECT_EQ(layout.start_x, 7);
  EXPECT_EQ(layout.start_y, 2);
  EXPECT_EQ(layout.goal_x, 3);
  EXPECT_EQ(layout.goal_y, 17);
  // Lava rows y = 9..11 for x = 1..9, nothing else.
  for (int y = 1; y < 20; ++y) {
    for (int x = 1; x < 20; ++x) {
      const bool lava = y >= 9 && y <= 11 && x <= 9;
      EXPECT_EQ(layout.at(x, y) == Cell::Lava, lava) << x << "," << y;
    }
  }
  EXPECT_EQ(count_cells(layout, Cell::Lava), 27);
  EXPECT_EQ(count_cells(layout, Cell::Goal), 1);
  EXPECT_EQ(count_cells(layout, Cell::Wall), 4 * 20);
  EXPECT_EQ(floor_cell_count(layout), 19 * 19 - 27 - 1);
  EXPECT_EQ(layout.at(layout.start_x, layout.start_y), Cell::Floor);
}

TEST(Layout, V1MatchesSpec) {
  Layout layout;
  ASSERT_TRUE(builtin_layout("v1", &layout).is_ok());
  EXPECT_EQ(layout.start_x, 7);
  EXPECT_EQ(layout.start_y, 3);
  EXPECT_EQ(layout.goal_x, 16);
  EXPECT_EQ(layout.goal_y, 15);
  // Lava per row of the docs/decisions.md D1 picture, rows 1..19: 1,3,3,2,1,0,0,0,0,1,2,4,6,2,1,1,3,3,4.
  EXPECT_EQ(count_cells(layout, Cell::Lava), 37);
  EXPECT_EQ(layout.at(1, 1), Cell::Lava);
  EXPECT_EQ(layout.at(19, 17), Cell::Lava);
  EXPECT_EQ(layout.at(10, 10), Cell::Lava);
  EXPECT_EQ(layout.at(2, 1), Cell::Floor);
  EXPECT_EQ(floor_cell_count(layout), 19 * 19 - 37 - 1);
}

TEST(Layout, FormatGivesTheSpecTextBack) {
  char text[kLayoutTextCapacity];
  Layout layout;
  ASSERT_TRUE(builtin_layout("v0", &layout).is_ok());
  format_layout(layout, text, sizeof(text));
  EXPECT_STREQ(text, kSpecV0);
  ASSERT_TRUE(builtin_layout("v1", &layout).is_ok());
  format_layout(layout, text, sizeof(text));
  EXPECT_STREQ(text, kSpecV1);
}

TEST(Layout, UnknownBuiltinIsRefused) {
  Layout layout;
  const Status status = builtin_layout("v2", &layout);
  ASSERT_FALSE(status.is_ok());
  EXPECT_NE(std::strstr(status.message(), "v2"), nullptr);
}

TEST(Layout, AcceptsWindowsLineEndingsAndTrailingBlankLines) {
  std::string text;
  for (const char* p = kSpecV1; *p; ++p) {
    if (*p == '\n') text += '\r';
    text += *p;
  }
  text += "\r\n\n  \n";
  Layout layout;
  ASSERT_TRUE(parse_layout(text.data(), text.size(), "crlf", &layout).is_ok());
  EXPECT_EQ(layout.goal_x, 16);
  EXPECT_EQ(count_cells(layout, Cell::Lava), 37);
}

TEST(Layout, RefusesShortAndLongRows) {
  const std::string map(kSpecV0);
  // Line 6 loses a character: 20 characters.
  expect_refused(map.substr(0, 5 * 22 + 3) + map.substr(5 * 22 + 4), "line 6, column 21", "20 characters");
  // Line 4 gains one: 22 characters.
  expect_refused(map.substr(0, 3 * 22 + 4) + "." + map.substr(3 * 22 + 4), "line 4, column 22", "22 characters");
  // An empty line 9 inside the map.
  expect_refused(map.substr(0, 8 * 22) + "\n" + map.substr(8 * 22), "line 9, column 1", "0 characters");
}

TEST(Layout, RefusesWrongRowCount) {
  std::string text(kSpecV0);
  text.resize(20 * 22);  // rows 0..19 only
  expect_refused(text, "line 21, column 1", "after 20 rows");
  text = kSpecV0;
  text += "#...................#\n";
  expect_refused(text, "line 22, column 1", "more than 21 rows");
}

TEST(Layout, RefusesUnknownCharacter) {
  expect_refused(with_char(kSpecV0, 5, 9, 'x'), "line 5, column 9", "unknown character 'x'");
  expect_refused(with_char(kSpecV0, 12, 3, '\t'), "line 12, column 3", "byte value 9");
}

TEST(Layout, RefusesMissingOrRepeatedStartAndGoal) {
  expect_refused(with_char(kSpecV0, 3, 8, '.'), "no start 'S'");
  expect_refused(with_char(kSpecV0, 18, 4, '.'), "no goal 'G'");
  expect_refused(with_char(kSpecV0, 7, 15, 'S'), "line 7, column 15", "second start");
  expect_refused(with_char(kSpecV0, 19, 2, 'G'), "line 19, column 2", "second goal");
}

TEST(Layout, RefusesOpenBorder) {
  expect_refused(with_char(kSpecV0, 1, 10, '.'), "line 1, column 10", "outer ring");
  expect_refused(with_char(kSpecV0, 14, 21, 'L'), "line 14, column 21", "outer ring");
  expect_refused(with_char(kSpecV0, 21, 1, '.'), "line 21, column 1", "outer ring");
}

// The text format cannot place the start on lava ('S' is a floor cell), so
// the check that the start is floor is exercised on a built Layout.
TEST(Layout, ValidateRefusesStartOnLava) {
  Layout layout;
  ASSERT_TRUE(builtin_layout("v0", &layout).is_ok());
  layout.start_x = 4;
  layout.start_y = 10;
  const Status status = validate_layout(layout);
  ASSERT_FALSE(status.is_ok());
  EXPECT_NE(std::strstr(status.message(), "line 11, column 5"), nullptr) << status.message();
  EXPECT_NE(std::strstr(status.message(), "'L'"), nullptr) << status.message();
  layout.start_x = 3;
  layout.start_y = 17;  // on the goal
  EXPECT_FALSE(validate_layout(layout).is_ok());
  layout.start_x = 7;
  layout.start_y = 2;
  EXPECT_TRUE(validate_layout(layout).is_ok());
}

TEST(Layout, LoadsMapFilesAndNamesMissingOnes) {
  // One directory per test: CTest runs tests as concurrent processes.
  const std::string root = std::string(MAORL_BINARY_DIR) + "/test_env_layout_tmp";
  ::mkdir(root.c_str(), 0755);
  const std::string directory = root + "/LoadsMapFilesAndNamesMissingOnes";
  ::mkdir(directory.c_str(), 0755);
  const std::string path = directory + "/swapped.txt";
  // v1 with start and goal exchanged.
  std::string text = with_char(kSpecV1, 4, 8, 'G');
  text = with_char(text.c_str(), 16, 17, 'S');
  std::FILE* file = std::fopen(path.c_str(), "wb");
  ASSERT_NE(file, nullptr);
  std::fwrite(text.data(), 1, text.size(), file);
  std::fclose(file);

  Layout layout;
  ASSERT_TRUE(load_layout(path.c_str(), &layout).is_ok());
  EXPECT_STREQ(layout.name, "swapped");
  EXPECT_EQ(layout.start_x, 16);
  EXPECT_EQ(layout.start_y, 15);
  EXPECT_EQ(layout.goal_x, 7);
  EXPECT_EQ(layout.goal_y, 3);

  ASSERT_TRUE(load_layout("v0", &layout).is_ok());
  EXPECT_EQ(layout.goal_y, 17);

  const std::string missing = directory + "/missing.txt";
  const Status status = load_layout(missing.c_str(), &layout);
  ASSERT_FALSE(status.is_ok());
  EXPECT_NE(std::strstr(status.message(), "missing.txt"), nullptr) << status.message();

  // A malformed file's error names the file as given, with line and column.
  file = std::fopen(path.c_str(), "wb");
  ASSERT_NE(file, nullptr);
  const std::string bad = with_char(kSpecV1, 9, 2, '?');
  std::fwrite(bad.data(), 1, bad.size(), file);
  std::fclose(file);
  const Status bad_status = load_layout(path.c_str(), &layout);
  ASSERT_FALSE(bad_status.is_ok());
  EXPECT_NE(std::strstr(bad_status.message(), path.c_str()), nullptr) << bad_status.message();
  EXPECT_NE(std::strstr(bad_status.message(), "line 9, column 2"), nullptr) << bad_status.message();
  std::remove(path.c_str());
}

}  // namespace
}  // namespace maorl
