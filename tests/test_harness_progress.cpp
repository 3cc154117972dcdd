// Progress with an ETA (harness/io/progress.h): the duration and ETA texts, the
// two forms of the reporter byte for byte, and the commands' lines when
// stderr is a pipe (one line per update, no carriage return) and when it is a
// pseudo-terminal (one line rewritten in place).
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <poll.h>
#include <pty.h>
#include <string>
#include <sys/wait.h>
#include <unistd.h>

#include "harness/io/progress.h"
#include "tests/harness_test_util.h"

namespace maorl::testing {
namespace {

TEST(Progress, DurationsAndEta) {
  EXPECT_EQ(format_duration(0.04), "0.0s");
  EXPECT_EQ(format_duration(12.34), "12.3s");
  EXPECT_EQ(format_duration(59.96), "1m00s");  // never "60.0s"
  EXPECT_EQ(format_duration(185.0), "3m05s");
  EXPECT_EQ(format_duration(3599.4), "59m59s");
  EXPECT_EQ(format_duration(3600.0), "1h00m");
  EXPECT_EQ(format_duration(7620.0), "2h07m");
  EXPECT_EQ(format_duration(-1.0), "0.0s");
  EXPECT_EQ(eta_text(3.0, 0.0, 10.0), "ETA --");  // nothing done: no rate yet
  EXPECT_EQ(eta_text(10.0, 2.0, 3.0), "ETA 15.0s");
  EXPECT_EQ(eta_text(60.0, 1.0, 2.0), "ETA 2m00s");
  EXPECT_EQ(eta_text(10.0, 5.0, 0.0), "ETA 0.0s");
}

std::string reporter_bytes(bool terminal) {
  FILE* f = std::tmpfile();
  EXPECT_NE(f, nullptr);
  {
    ProgressReporter reporter(f, terminal);
    reporter.status("abc");
    reporter.status("x");
    reporter.line("event");
    const std::string next = "yz";
    reporter.line("more", &next);
  }  // the destructor ends an open status line
  std::rewind(f);
  std::string bytes;
  char buffer[256];
  size_t n;
  while ((n = std::fread(buffer, 1, sizeof(buffer), f)) > 0) bytes.append(buffer, n);
  std::fclose(f);
  return bytes;
}

TEST(Progress, OneLinePerUpdateOrOneLineRewrittenInPlace) {
  EXPECT_EQ(reporter_bytes(false), "abc\nx\nevent\nmore\n");
  // "\r" + text, spaces over the rest of the longer previous text; a line
  // that stays replaces the status, which is drawn again below it.
  EXPECT_EQ(reporter_bytes(true), "\rabc\rx  \revent\n\rx\rmore\n\ryz\n");
}

size_t count_of(const std::string& text, const std::string& what) {
  size_t n = 0;
  for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

// stderr a pipe: the run's and the sweep's progress lines carry elapsed and
// ETA, each update on its own line, and no carriage return anywhere.
TEST(Progress, NotATerminalGivesOneLinePerUpdate) {
  const std::string dir = temp_dir("progress_pipe");
  const CommandResult run = run_maorl("run --env v0 --agent online --episodes 3 --out " + dir + "/run");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_EQ(run.output.find('\r'), std::string::npos) << run.output;
  const size_t at = run.output.find("\nepisode 3/3  steps/s ");
  ASSERT_NE(at, std::string::npos) << run.output;
  const std::string line = run.output.substr(at + 1, run.output.find('\n', at + 1) - at - 1);
  EXPECT_NE(line.find("  elapsed "), std::string::npos) << line;
  EXPECT_EQ(line.substr(line.size() - 10), "  ETA 0.0s") << line;

  const CommandResult sweep =
      run_maorl("sweep --envs v0 --agents online --seeds 0-1 --episodes 2 --jobs 1 --out " + dir + "/sweep");
  ASSERT_EQ(sweep.exit_code, 0) << sweep.output;
  EXPECT_EQ(sweep.output.find('\r'), std::string::npos) << sweep.output;
  EXPECT_NE(sweep.output.find("maorl sweep: 0/2 done (0 skipped), 0 running, 0 failed, elapsed "), std::string::npos)
      << sweep.output;
  EXPECT_NE(sweep.output.find(", ETA --  start v0-online-seed0\n"), std::string::npos) << sweep.output;
  EXPECT_NE(sweep.output.find("maorl sweep: 2/2 done (0 skipped), 0 running, 0 failed, elapsed "), std::string::npos);
  EXPECT_NE(sweep.output.find(", ETA 0.0s  finished v0-online-seed1 in "), std::string::npos) << sweep.output;
  // Every status line has its ETA.
  EXPECT_EQ(count_of(sweep.output, "maorl sweep: "), count_of(sweep.output, ", ETA ") + 1) << sweep.output;  // + the table line
}

// The maorl binary with stderr (and stdout) on a pseudo-terminal: all it writes.
std::string output_on_a_terminal(const std::string& args) {
  int master = -1;
  winsize size{};
  size.ws_col = 200;
  size.ws_row = 24;
  const pid_t pid = ::forkpty(&master, nullptr, nullptr, &size);
  if (pid < 0) return "forkpty failed";
  if (pid == 0) {
    const std::string command = std::string(MAORL_BINARY_DIR) + "/harness/maorl " + args;
    ::execl("/bin/sh", "sh", "-c", command.c_str(), (char*)nullptr);
    ::_exit(127);
  }
  std::string output;
  char buffer[4096];
  for (;;) {
    const ssize_t n = ::read(master, buffer, sizeof(buffer));
    if (n > 0) {
      output.append(buffer, (size_t)n);
    } else if (n < 0 && errno == EINTR) {
      continue;
    } else {
      break;  // EIO once the child has closed the terminal
    }
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  ::close(master);
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) output += "\n[exit status " + std::to_string(status) + "]";
  return output;
}

TEST(Progress, OnATerminalOneLineIsRewrittenInPlace) {
  const std::string dir = temp_dir("progress_tty");
  const std::string run = output_on_a_terminal("run --env v0 --agent online --episodes 100 --out " + dir + "/run");
  EXPECT_EQ(run.find("[exit status"), std::string::npos) << run;
  // The status line starts with a carriage return and is ended once, by the
  // line break the reporter writes when the run is done (the terminal turns
  // "\n" into "\r\n").
  const size_t last = run.rfind("\repisode 100/100  steps/s ");
  ASSERT_NE(last, std::string::npos) << run;
  const size_t end = run.find("\r\n", last + 1);
  ASSERT_NE(end, std::string::npos) << run;
  const std::string line = run.substr(last + 1, end - last - 1);
  EXPECT_NE(line.find("  elapsed "), std::string::npos) << line;
  EXPECT_NE(line.find("  ETA 0.0s"), std::string::npos) << line;
  EXPECT_EQ(line.find('\n'), std::string::npos);
  // Every update before it rewrote the same line: no update ends a line.
  const size_t first = run.find("\repisode ");
  ASSERT_NE(first, std::string::npos);
  EXPECT_EQ(run.substr(first, last - first).find('\n'), std::string::npos) << run;
  // A terminal's line is rewritten every 0.5 s: a run that took a second or
  // more was drawn at least twice.
  const double elapsed = std::strtod(line.c_str() + line.find("  elapsed ") + 10, nullptr);
  if (elapsed >= 1.0) {
    EXPECT_GE(count_of(run, "\repisode "), 2u) << run;
  }

  const std::string sweep =
      output_on_a_terminal("sweep --envs v0 --agents online --seeds 0-1 --episodes 2 --jobs 1 --out " + dir + "/sweep");
  EXPECT_EQ(sweep.find("[exit status"), std::string::npos) << sweep;
  // Events are lines of their own; the status line is rewritten below them.
  EXPECT_NE(sweep.find("\rmaorl sweep: start v0-online-seed0"), std::string::npos) << sweep;
  EXPECT_NE(sweep.find("\rmaorl sweep: finished v0-online-seed1 in "), std::string::npos) << sweep;
  EXPECT_NE(sweep.find("\rmaorl sweep: 2/2 done (0 skipped), 0 running, 0 failed, elapsed "), std::string::npos) << sweep;
  EXPECT_EQ(sweep.find(", ETA --  start"), std::string::npos) << "an event is not appended to the status on a terminal";
}

}  // namespace
}  // namespace maorl::testing
