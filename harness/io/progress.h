// Progress of long commands on stderr (issue 13): `run`, `resume`, `sweep`,
// `model train` and `profile` report what is done, the time elapsed and an
// estimate of the time left (ETA).
//
// On a terminal (isatty) the status is one line rewritten in place: a
// carriage return, the text, and spaces over what is left of the previous
// text (no escape sequences, so it works on any terminal, TERM=dumb too);
// lines that must stay (a sweep's "finished ..." events) are printed above
// it. When stderr is not a terminal (a log file, a pipe, a sweep's run log)
// every update is one line ending in '\n' and no carriage return is ever
// written, as before.
//
// The clock is read only by the drivers that own a reporter (harness/cmd_*),
// never in engine state: progress changes no number a run computes.
#pragma once

#include <cstdio>
#include <string>

namespace maorl {

// "0.4s", "12.3s", "3m05s", "2h07m": seconds with one decimal below a
// minute, then whole minutes and seconds, then hours and minutes.
std::string format_duration(double seconds);

// The estimate of the time left: "ETA 3m05s". `done` units took `elapsed`
// seconds in this process and `remaining` are left; "ETA --" while nothing
// is done yet (no rate to extrapolate), "ETA 0.0s" when nothing is left.
std::string eta_text(double elapsed, double done, double remaining);

class ProgressReporter {
 public:
  // terminal: rewrite one status line in place (see above); false: one line
  // per update. stream_is_terminal(out) is what the commands pass.
  ProgressReporter(FILE* out, bool terminal);
  ~ProgressReporter();
  ProgressReporter(const ProgressReporter&) = delete;
  ProgressReporter& operator=(const ProgressReporter&) = delete;

  static bool stream_is_terminal(FILE* out);

  bool terminal() const { return terminal_; }
  // The current status: on a terminal it replaces the previous status line;
  // otherwise it is printed as one line.
  void status(const std::string& text);
  // A line that stays: on a terminal it is printed above the status line,
  // which is drawn again below it (as `next_status`, when given, which
  // saves drawing the old status only to replace it).
  void line(const std::string& text, const std::string* next_status = nullptr);
  // Ends a status line left open on a terminal (the destructor calls it), so
  // whatever is printed next starts on a line of its own.
  void finish();

 private:
  void draw(const std::string& text);
  FILE* out_;
  bool terminal_;
  int columns_ = 0;     // the terminal's width (0: unknown, nothing is cut)
  size_t drawn_ = 0;    // bytes of the status line on screen
  bool open_ = false;   // a status line is on screen without its '\n'
  std::string status_;  // the last status, redrawn below a line()
};

}  // namespace maorl
