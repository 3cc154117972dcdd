// PNG copies of the SVG figures, rendered by librsvg's command-line tool
// `rsvg-convert` (Debian librsvg2-bin) in a child process: no library is
// linked into maorl, a missing converter is a one-line note rather than a
// build dependency, and the SVG stays the reproducible source of record.
// The PNG has the SVG's width and height in pixels (96 dpi, 1 px per SVG
// unit). docs/performance.md has the time per figure.
#pragma once

#include <string>

#include "core/status.h"

namespace maorl {

// The converter's path (PATH searched for rsvg-convert), or "" when absent.
std::string png_converter();

// Renders `svg_path` to the same name with ".png" for ".svg" (written under
// a temporary name and renamed, so a reader never sees half a PNG) and
// returns that name in *png_path. `converter` is png_converter()'s answer.
Status svg_to_png(const std::string& converter, const std::string& svg_path, std::string* png_path);

// The name of the PNG beside `svg_path`.
std::string png_path_for(const std::string& svg_path);

}  // namespace maorl
