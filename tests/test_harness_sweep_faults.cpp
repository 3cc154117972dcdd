// Sweeps survive faults (issue 16, docs/reliability.md "Crash safety"):
// `maorl sweep` killed by SIGKILL at deterministic but varied moments and
// rerun with the same command ends with every run's state hash equal to an
// uninterrupted sweep's; a full disk stops the sweep with one clear line and
// leaves no half-written table.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

#include "core/rng.h"
#include "tests/harness_test_util.h"

namespace maorl::testing {
namespace {

const char* kRuns[] = {"fuzzroom-online-seed0", "fuzzroom-online-seed1", "fuzzroom-gradalign-seed0",
                       "fuzzroom-gradalign-seed1", "fuzzroom-mborl-seed0", "fuzzroom-mborl-seed1"};

std::string small_map(const std::string& dir) {
  std::string map;
  for (int y = 0; y < 21; ++y) {
    for (int x = 0; x < 21; ++x) {
      char c = (y >= 1 && y <= 5 && x >= 1 && x <= 7) ? '.' : '#';
      if (x == 1 && y == 1) c = 'S';
      if (x == 7 && y == 5) c = 'G';
      if (x == 4 && y == 3) c = 'L';
      map += c;
    }
    map += '\n';
  }
  const std::string path = dir + "/fuzzroom.txt";
  FILE* f = std::fopen(path.c_str(), "wb");
  std::fwrite(map.data(), 1, map.size(), f);
  std::fclose(f);
  return path;
}

std::vector<std::string> sweep_args(const std::string& map, const std::string& out) {
  return {"sweep",           "--envs", map,          "--agents", "online,gradalign,mborl", "--seeds", "0-1",
          "--episodes",      "8",      "--jobs",     "2",        "--snapshot-every",       "40",      "--set",
          "env.max_steps=60", "--set", "sngp.epochs=3", "--set",   "sngp.features=64",       "--set",   "sngp.hidden=32",
          "--out",           out};
}

struct Child {
  pid_t pid = -1;
  int status = 0;
};

// Starts the sweep in its own process group with the given file-size limit
// (0: none), output to log.
Child start_sweep(const std::vector<std::string>& args, const std::string& log, rlim_t file_size_limit = 0) {
  const std::string binary = std::string(MAORL_BINARY_DIR) + "/harness/maorl";
  Child child;
  child.pid = fork();
  if (child.pid == 0) {
    setpgid(0, 0);
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    dup2(fd, 1);
    dup2(fd, 2);
    if (file_size_limit > 0) {
      std::signal(SIGXFSZ, SIG_IGN);  // write() then fails with EFBIG, as on a full disk
      rlimit limit{file_size_limit, file_size_limit};
      if (setrlimit(RLIMIT_FSIZE, &limit) != 0) _exit(3);
    }
    std::vector<char*> argv{const_cast<char*>(binary.c_str())};
    for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    execv(binary.c_str(), argv.data());
    _exit(127);
  }
  setpgid(child.pid, child.pid);
  return child;
}

// Waits until no process of the group is left (the runs die with the sweep).
bool group_gone(pid_t group, double seconds) {
  const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (std::chrono::steady_clock::now() < until) {
    if (::kill(-group, 0) != 0 && errno == ESRCH) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return false;
}

std::string state_hash_of(const std::string& out, const char* run) {
  const std::string json = read_text(out + "/runs/" + run + "/summary.json");
  const size_t at = json.find("\"state_hash\": \"");
  return at == std::string::npos ? "" : json.substr(at + 15, 18);
}

// table.csv without its wall_seconds_mean column (index 7).
std::string without_wall_time(const std::string& csv) {
  std::string out;
  int column = 0;
  for (char c : csv) {
    if (c == '\n') column = 0;
    if (column != 7) out.push_back(c);
    if (c == ',') ++column;
  }
  return out;
}

TEST(SweepFaults, SigkilledSweepRerunEndsWithTheUninterruptedStateHashes) {
  const std::string root = temp_dir("sweep_kill");
  const std::string map = small_map(root);
  const std::string reference = root + "/reference";
  const auto started = std::chrono::steady_clock::now();
  Child ref = start_sweep(sweep_args(map, reference), root + "/reference.log");
  ASSERT_EQ(waitpid(ref.pid, &ref.status, 0), ref.pid);
  const double sweep_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  ASSERT_TRUE(WIFEXITED(ref.status) && WEXITSTATUS(ref.status) == 0) << read_text(root + "/reference.log");
  for (const char* run : kRuns) ASSERT_FALSE(state_hash_of(reference, run).empty()) << run;

  // Kill moments: fractions of the uninterrupted sweep's wall time from a
  // named stream, so they differ from kill to kill but replay exactly; each
  // rerun of the same command continues where the killed one stopped.
  const std::string out = root + "/killed";
  Rng rng = Rng::from_stream(16, "sweep-kill-moments");
  int kills_landed = 0;
  for (int kill_index = 0; kill_index < 5; ++kill_index) {
    const double fraction = 0.05 + 0.5 * rng.uniform_double();
    Child c = start_sweep(sweep_args(map, out), root + "/killed.log");
    std::this_thread::sleep_for(std::chrono::duration<double>(fraction * sweep_seconds));
    int status = 0;
    if (waitpid(c.pid, &status, WNOHANG) == 0) {
      ::kill(c.pid, SIGKILL);  // the sweep only: its runs must die with it
      waitpid(c.pid, &status, 0);
      ++kills_landed;
      EXPECT_TRUE(group_gone(c.pid, 20.0)) << "a run outlived the killed sweep";
      ::kill(-c.pid, SIGKILL);
    }
    std::printf("kill %d at %.2f of the sweep's %.1f s: %s\n", kill_index, fraction, sweep_seconds,
                WIFSIGNALED(status) ? "killed" : "had finished");
  }
  // Each rerun has less left to do, so how many of the later kills land
  // depends on the machine's load (CI saw 2 of 5 on a loaded machine); the
  // first, on an empty folder at 5-55% of the full sweep's time, lands.
  EXPECT_GE(kills_landed, 1) << "no kill landed while the sweep ran";

  // Runs that would take minutes die with their sweep at once.
  std::vector<std::string> long_args = sweep_args(map, root + "/long");
  long_args[8] = "400";  // --episodes
  Child long_sweep = start_sweep(long_args, root + "/long.log");
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  ::kill(long_sweep.pid, SIGKILL);
  waitpid(long_sweep.pid, &long_sweep.status, 0);
  EXPECT_TRUE(group_gone(long_sweep.pid, 3.0)) << "a run outlived the killed sweep";
  ::kill(-long_sweep.pid, SIGKILL);
  Child last = start_sweep(sweep_args(map, out), root + "/killed.log");
  ASSERT_EQ(waitpid(last.pid, &last.status, 0), last.pid);
  ASSERT_TRUE(WIFEXITED(last.status) && WEXITSTATUS(last.status) == 0) << read_text(root + "/killed.log");
  for (const char* run : kRuns) EXPECT_EQ(state_hash_of(out, run), state_hash_of(reference, run)) << run;
  // The table equals the uninterrupted one but for the wall-time column.
  EXPECT_EQ(without_wall_time(read_text(out + "/table.csv")), without_wall_time(read_text(reference + "/table.csv")));
}

TEST(SweepFaults, ADiskFullSweepStopsWithOneLineAndNoHalfWrittenTable) {
  const std::string root = temp_dir("sweep_full");
  const std::string map = small_map(root);
  const std::string out = root + "/sweep";
  // A file-size limit below a gradalign snapshot: the runs' snapshot writes
  // fail as on a full disk.
  Child full = start_sweep(sweep_args(map, out), root + "/full.log", 8 * 1024);
  ASSERT_EQ(waitpid(full.pid, &full.status, 0), full.pid);
  const std::string log = read_text(root + "/full.log");
  EXPECT_TRUE(WIFEXITED(full.status) && WEXITSTATUS(full.status) == 1) << log;
  EXPECT_NE(log.find("maorl: error: the disk is full ("), std::string::npos) << log;
  EXPECT_NE(log.find("File too large"), std::string::npos) << log;
  struct stat info;
  EXPECT_NE(::stat((out + "/table.csv").c_str(), &info), 0) << "no table from an unfinished sweep";
  EXPECT_NE(::stat((out + "/table.csv.tmp").c_str(), &info), 0);

  // With space again, the same command finishes; then a table write that
  // hits the limit keeps the complete table it would have replaced.
  Child again = start_sweep(sweep_args(map, out), root + "/again.log");
  ASSERT_EQ(waitpid(again.pid, &again.status, 0), again.pid);
  ASSERT_TRUE(WIFEXITED(again.status) && WEXITSTATUS(again.status) == 0) << read_text(root + "/again.log");
  const std::string table = read_text(out + "/table.csv");
  ASSERT_GT(table.size(), 200u);
  std::vector<std::string> aggregate = sweep_args(map, out);
  aggregate.push_back("--aggregate-only");
  Child small = start_sweep(aggregate, root + "/aggregate.log", 128);
  ASSERT_EQ(waitpid(small.pid, &small.status, 0), small.pid);
  const std::string aggregate_log = read_text(root + "/aggregate.log");
  EXPECT_TRUE(WIFEXITED(small.status) && WEXITSTATUS(small.status) == 1) << aggregate_log;
  EXPECT_NE(aggregate_log.find("(disk full?)"), std::string::npos) << aggregate_log;
  EXPECT_EQ(read_text(out + "/table.csv"), table);
  EXPECT_NE(::stat((out + "/table.csv.tmp").c_str(), &info), 0);
  EXPECT_NE(::stat((out + "/improvement.csv.tmp").c_str(), &info), 0);
}

}  // namespace
}  // namespace maorl::testing
