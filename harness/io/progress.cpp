#include "harness/io/progress.h"

#include <cmath>
#include <sys/ioctl.h>
#include <unistd.h>

namespace maorl {

std::string format_duration(double seconds) {
  if (!(seconds >= 0.0)) seconds = 0.0;
  char text[48];
  if (seconds < 59.95) {
    std::snprintf(text, sizeof(text), "%.1fs", seconds);
  } else if (seconds < 3600.0 - 0.5) {
    const long whole = std::lround(seconds);
    std::snprintf(text, sizeof(text), "%ldm%02lds", whole / 60, whole % 60);
  } else {
    const long minutes = std::lround(seconds / 60.0);
    std::snprintf(text, sizeof(text), "%ldh%02ldm", minutes / 60, minutes % 60);
  }
  return text;
}

std::string eta_text(double elapsed, double done, double remaining) {
  if (remaining <= 0.0) return "ETA " + format_duration(0.0);
  if (!(done > 0.0) || !(elapsed >= 0.0)) return "ETA --";
  return "ETA " + format_duration(elapsed / done * remaining);
}

ProgressReporter::ProgressReporter(FILE* out, bool terminal) : out_(out), terminal_(terminal) {
  winsize size{};
  if (terminal_ && ::ioctl(::fileno(out_), TIOCGWINSZ, &size) == 0 && size.ws_col > 1) columns_ = size.ws_col;
}

ProgressReporter::~ProgressReporter() { finish(); }

bool ProgressReporter::stream_is_terminal(FILE* out) { return ::isatty(::fileno(out)) == 1; }

void ProgressReporter::draw(const std::string& text) {
  std::string shown = text;
  // A line wider than the terminal wraps, and the carriage return would then
  // rewrite only its last row: cut it to the width (at a UTF-8 boundary).
  if (columns_ > 0 && shown.size() > (size_t)columns_ - 1) {
    size_t cut = (size_t)columns_ - 1;
    while (cut > 0 && ((unsigned char)shown[cut] & 0xC0) == 0x80) --cut;
    shown.resize(cut);
  }
  std::string padded = "\r" + shown;
  if (drawn_ > shown.size()) padded.append(drawn_ - shown.size(), ' ');
  std::fputs(padded.c_str(), out_);
  std::fflush(out_);
  drawn_ = shown.size();
  open_ = true;
}

void ProgressReporter::status(const std::string& text) {
  status_ = text;
  if (!terminal_) {
    std::fprintf(out_, "%s\n", text.c_str());
    std::fflush(out_);
    return;
  }
  draw(text);
}

void ProgressReporter::line(const std::string& text, const std::string* next_status) {
  if (next_status != nullptr) status_ = *next_status;
  if (!terminal_) {
    std::fprintf(out_, "%s\n", text.c_str());
    std::fflush(out_);
    return;
  }
  if (open_) {
    // Overwrite the status with the line, then draw the status below it.
    std::string padded = "\r" + text;
    if (drawn_ > text.size()) padded.append(drawn_ - text.size(), ' ');
    std::fprintf(out_, "%s\n", padded.c_str());
    drawn_ = 0;
    open_ = false;
    if (!status_.empty()) draw(status_);
  } else {
    std::fprintf(out_, "%s\n", text.c_str());
    if (next_status != nullptr) draw(status_);
  }
  std::fflush(out_);
}

void ProgressReporter::finish() {
  if (!open_) return;
  std::fputs("\n", out_);
  std::fflush(out_);
  open_ = false;
  drawn_ = 0;
}

}  // namespace maorl
