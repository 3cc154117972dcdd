// File-system helpers for the harness commands: folders, whole-file atomic
// writes (temp file, fsync, rename: a crash never leaves a half-written
// file under the real name) and whole-file reads.
#pragma once

#include <string>
#include <vector>

#include "core/status.h"

namespace maorl {

bool path_exists(const std::string& path);
Status make_dirs(const std::string& path);
Status write_file_atomic(const std::string& path, const std::string& text);
bool read_text_file(const std::string& path, std::string* text);
// Splits one line of the project's own CSV files (metrics.csv, table.csv,
// heatmaps: no quoting) into cells; a trailing newline is not a cell.
std::vector<std::string> split_csv_line(const std::string& line);

}  // namespace maorl
