// Crash safety and disk-full behaviour of run snapshots (issue 8, docs/decisions.md D39).
//
// Crash safety: a child process runs a real engine and writes a snapshot to
// the same path every 100 steps, resuming from that path first, exactly as
// `maorl run --snapshot-every` followed by `maorl resume` does. The parent
// SIGKILLs it after a pseudo-random delay of up to three measured
// step+write cycles, or 0..150 us after the child's .tmp appears (so kills
// land before, between and inside writes) and then checks what a resume would see: the file at
// the final path is either absent (no commit yet) or a complete snapshot
// that restores and whose state hash matches its header; a leftover
// "<path>.tmp" is never complete-looking unless it really is complete.
//
// Disk full: a child writes with RLIMIT_FSIZE below the snapshot size
// (SIGXFSZ ignored, so write() fails with EFBIG like on a full disk); the
// write must fail with a message naming the file, and the previous snapshot
// at the path must still restore.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <string>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "core/rng.h"
#include "core/snapshot.h"
#include "harness/engine/engine.h"
#include "harness_test_util.h"

namespace maorl {
namespace {

using maorl::testing::make_config;
using maorl::testing::make_engine;
using maorl::testing::temp_dir;

constexpr int kKills = 60;
constexpr int kMaxKills = 240;
constexpr int kStepsBetweenSnapshots = 100;

RunConfig crash_config() {
  // The online agent with its full 10000-row replay: a ~0.4 MB snapshot,
  // so a good share of the child's time is spent writing it.
  RunConfig config = make_config("v0", "online", 11, 100000);
  return config;
}

bool file_exists(const std::string& path) {
  struct stat info;
  return ::stat(path.c_str(), &info) == 0;
}

void sleep_microseconds(int64_t us) {
  timespec ts;
  ts.tv_sec = (time_t)(us / 1000000);
  ts.tv_nsec = (long)((us % 1000000) * 1000);
  while (nanosleep(&ts, &ts) != 0) {
  }
}

// What a resume would get from `path`: restores into `engine` (built
// without fresh state) and returns the step, or an error.
Status restore_and_check(Engine& engine, const std::string& path, uint64_t* step) {
  SnapshotReader reader;
  MAORL_TRY(reader.open(path.c_str()));
  MAORL_TRY(engine_restore_snapshot(engine, path.c_str()));
  if (engine_state_hash(engine) != reader.state_hash()) {
    return Status::error("restored state hash differs from the header of '%s'", path.c_str());
  }
  *step = reader.step();
  return Status::ok();
}

// The child: resume from `path` if it exists, then step and snapshot until
// killed. Never returns.
[[noreturn]] void snapshot_writer_child(Engine& engine, const std::string& path) {
  if (file_exists(path)) {
    const Status status = engine_restore_snapshot(engine, path.c_str());
    if (!status.is_ok()) {
      std::fprintf(stderr, "child: resume failed: %s\n", status.message());
      _exit(3);
    }
  }
  while (true) {
    for (int i = 0; i < kStepsBetweenSnapshots; ++i) {
      EpisodeMetrics metrics;
      engine_step(engine, &metrics);
    }
    const Status status = engine_write_snapshot(engine, path.c_str());
    if (!status.is_ok()) {
      std::fprintf(stderr, "child: snapshot failed: %s\n", status.message());
      _exit(4);
    }
  }
}

TEST(HarnessCrash, SigkillDuringSnapshotWritesNeverLeavesAPartialFile) {
  const std::string dir = temp_dir("crash");
  const std::string path = dir + "/run.snap";
  const std::string temp_path = path + ".tmp";
  const RunConfig config = crash_config();
  std::unique_ptr<Engine> child_engine = make_engine(config);  // forked into every child
  std::unique_ptr<Engine> checker(new Engine());
  ASSERT_TRUE(engine_init(config, false, checker.get()).is_ok());

  // The kill delays span about three step+write cycles of a child, measured
  // here (from fork to the first commit), so they land at every phase of a
  // cycle on a fast machine and under the sanitizers alike.
  int64_t cycle_us = 0;
  {
    const std::string calibration_path = dir + "/calibration.snap";
    const auto start = std::chrono::steady_clock::now();
    const pid_t child = fork();
    ASSERT_GE(child, 0);
    if (child == 0) snapshot_writer_child(*child_engine, calibration_path);
    while (!file_exists(calibration_path) &&
           std::chrono::steady_clock::now() - start < std::chrono::seconds(60)) {
      sleep_microseconds(200);
    }
    cycle_us = std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now() - start).count();
    ::kill(child, SIGKILL);
    waitpid(child, nullptr, 0);
    ASSERT_TRUE(file_exists(calibration_path)) << "the calibration child wrote no snapshot within 60 s";
  }
  const int64_t max_delay_us = std::max<int64_t>(3 * cycle_us, 2000);

  Rng rng = Rng::from_stream(20240611, "crash-kill-delays");
  bool committed = false;
  uint64_t last_step = 0;
  int partial_temp_files = 0;   // kills that landed inside a write
  int complete_temp_files = 0;  // kills between the fsync and the rename
  int steps_advanced = 0;       // kills after which the snapshot had moved on
  // At least kKills kills; more (up to kMaxKills) while the kills have not yet landed inside a write
  // or let the snapshot advance a few times, which a machine busier than at calibration can cause
  // (CI under ASan with a full load: 3 advances in 60 kills). The checks below stay as strict.
  int kills = 0;
  for (int kill_index = 0;
       kill_index < kKills || (kill_index < kMaxKills && (partial_temp_files == 0 || steps_advanced <= 3));
       ++kill_index) {
    ++kills;
    // Even kills: a delay anywhere in the cycle. Odd kills: aimed at a
    // write, whose data part takes only ~0.1-1 ms of a cycle: wait until the
    // child creates its .tmp, then kill within the next 0..150 us.
    const bool aim_at_write = kill_index % 2 == 1;
    const int64_t delay = (int64_t)rng.uniform_u64((uint64_t)(aim_at_write ? 150 : max_delay_us) + 1);
    ::unlink(temp_path.c_str());  // checked after the previous kill; a new one means a new write
    const pid_t child = fork();
    ASSERT_GE(child, 0);
    if (child == 0) snapshot_writer_child(*child_engine, path);
    if (aim_at_write) {
      const auto start = std::chrono::steady_clock::now();
      while (!file_exists(temp_path) && std::chrono::steady_clock::now() - start < std::chrono::microseconds(max_delay_us)) {
      }
    }
    sleep_microseconds(delay);
    ::kill(child, SIGKILL);
    int wait_status = 0;
    ASSERT_EQ(waitpid(child, &wait_status, 0), child);
    // The child must have died by our signal, not by a failure of its own.
    ASSERT_TRUE(WIFSIGNALED(wait_status) && WTERMSIG(wait_status) == SIGKILL)
        << "kill " << kill_index << ": child exited with status " << wait_status;

    if (!file_exists(path)) {
      EXPECT_FALSE(committed) << "kill " << kill_index << ": a committed snapshot disappeared";
    } else {
      uint64_t step = 0;
      const Status status = restore_and_check(*checker, path, &step);
      ASSERT_TRUE(status.is_ok()) << "kill " << kill_index << " after " << delay << " us: " << status.message();
      EXPECT_EQ(step % kStepsBetweenSnapshots, 0u);
      EXPECT_GE(step, last_step) << "kill " << kill_index << ": the snapshot went back in time";
      if (step > last_step) ++steps_advanced;
      last_step = step;
      committed = true;
    }
    if (file_exists(temp_path)) {
      // The engine never opens the temporary file, but the reader must not
      // mistake a torn one for a snapshot either.
      SnapshotReader reader;
      if (reader.open(temp_path.c_str()).is_ok()) {
        uint64_t step = 0;
        const Status status = restore_and_check(*checker, temp_path, &step);
        EXPECT_TRUE(status.is_ok()) << "a .tmp that passes the reader does not restore: " << status.message();
        ++complete_temp_files;
      } else {
        ++partial_temp_files;
      }
    }
  }
  std::printf("crash test: %d kills at 0..%lld us (cycle %lld us), %d inside a write (torn .tmp refused), "
              "%d after fsync before rename, final snapshot at step %llu, advanced %d times\n",
              kills, (long long)max_delay_us, (long long)cycle_us, partial_temp_files, complete_temp_files,
              (unsigned long long)last_step, steps_advanced);
  ASSERT_TRUE(committed) << "no kill happened after a commit";
  // Without kills inside writes the test would not test what it claims.
  EXPECT_GT(partial_temp_files, 0) << "no kill landed inside a snapshot write";
  EXPECT_GT(steps_advanced, 3) << "the children hardly made progress between kills";

  // The surviving snapshot resumes bit-exactly: a fresh run stepped to the
  // same step has the same state, and both continue identically.
  std::unique_ptr<Engine> reference = make_engine(config);
  for (uint64_t s = 0; s < last_step; ++s) {
    EpisodeMetrics metrics;
    engine_step(*reference, &metrics);
  }
  uint64_t step = 0;
  ASSERT_TRUE(restore_and_check(*checker, path, &step).is_ok());
  ASSERT_EQ(engine_state_hash(*checker), engine_state_hash(*reference));
  for (int s = 0; s < 300; ++s) {
    EpisodeMetrics a, b;
    engine_step(*checker, &a);
    engine_step(*reference, &b);
  }
  EXPECT_EQ(engine_state_hash(*checker), engine_state_hash(*reference));
  for (const std::string& file : {path, temp_path, dir + "/calibration.snap", dir + "/calibration.snap.tmp"}) {
    ::unlink(file.c_str());
  }
  ::rmdir(dir.c_str());
}

// Writes one snapshot with the file-size limit `limit_bytes` in a child and
// reports the writer's message through a pipe. Returns the child's verdict:
// 0 = the write failed (as it must), 1 = it succeeded.
int write_with_file_size_limit(Engine& engine, const std::string& path, rlim_t limit_bytes, std::string* message) {
  int pipe_fds[2];
  if (pipe(pipe_fds) != 0) return -1;
  const pid_t child = fork();
  if (child < 0) return -1;
  if (child == 0) {
    ::close(pipe_fds[0]);
    std::signal(SIGXFSZ, SIG_IGN);  // write() then fails with EFBIG, as on a full disk
    rlimit limit{limit_bytes, limit_bytes};
    if (setrlimit(RLIMIT_FSIZE, &limit) != 0) _exit(2);
    for (int i = 0; i < 50; ++i) {
      EpisodeMetrics metrics;
      engine_step(engine, &metrics);
    }
    const Status status = engine_write_snapshot(engine, path.c_str());
    const char* text = status.is_ok() ? "" : status.message();
    if (::write(pipe_fds[1], text, std::strlen(text)) < 0) _exit(2);
    _exit(status.is_ok() ? 1 : 0);
  }
  ::close(pipe_fds[1]);
  char buffer[1024];
  ssize_t n;
  message->clear();
  while ((n = ::read(pipe_fds[0], buffer, sizeof(buffer))) > 0) message->append(buffer, (size_t)n);
  ::close(pipe_fds[0]);
  int wait_status = 0;
  waitpid(child, &wait_status, 0);
  return WIFEXITED(wait_status) ? WEXITSTATUS(wait_status) : -1;
}

TEST(HarnessCrash, DiskFullGivesAClearErrorAndKeepsThePreviousSnapshot) {
  const std::string dir = temp_dir("diskfull");
  const std::string path = dir + "/run.snap";
  const RunConfig config = crash_config();
  std::unique_ptr<Engine> engine = make_engine(config);
  for (int i = 0; i < 200; ++i) {
    EpisodeMetrics metrics;
    engine_step(*engine, &metrics);
  }
  ASSERT_TRUE(engine_write_snapshot(*engine, path.c_str()).is_ok());
  const uint64_t good_hash = engine_state_hash(*engine);
  struct stat info;
  ASSERT_EQ(::stat(path.c_str(), &info), 0);
  const rlim_t snapshot_bytes = (rlim_t)info.st_size;

  std::unique_ptr<Engine> checker(new Engine());
  ASSERT_TRUE(engine_init(config, false, checker.get()).is_ok());
  // A limit inside the header's first buffer flush, and one half-way.
  for (const rlim_t limit : {(rlim_t)4096, snapshot_bytes / 2}) {
    SCOPED_TRACE(::testing::Message() << "file size limit " << limit << " of " << snapshot_bytes << " bytes");
    std::string message;
    ASSERT_EQ(write_with_file_size_limit(*engine, path, limit, &message), 0) << "the write did not fail";
    EXPECT_NE(message.find(path), std::string::npos) << "the message does not name the file: " << message;
    EXPECT_NE(message.find("File too large"), std::string::npos) << "the message does not say why: " << message;
    EXPECT_FALSE(file_exists(path + ".tmp")) << "the failed write left its temporary file";

    uint64_t step = 0;
    const Status status = restore_and_check(*checker, path, &step);
    ASSERT_TRUE(status.is_ok()) << status.message();
    EXPECT_EQ(step, 200u);
    EXPECT_EQ(engine_state_hash(*checker), good_hash);
  }
  ::unlink(path.c_str());
  ::rmdir(dir.c_str());
}

}  // namespace
}  // namespace maorl
