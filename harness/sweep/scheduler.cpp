// The processes of a sweep: each run is `maorl run` (or `maorl resume` from
// its latest snapshot) of this same binary, at most --jobs at a time, with a
// progress line on stderr; SIGINT/SIGTERM stop the runs, and a run that found
// the disk full stops the starting of more.
//
// Like cmd_run.cpp this file reads the wall clock, but only for the progress
// line: nothing it measures feeds back into a run.
#include <cerrno>
#include <chrono>
#include <climits>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <fcntl.h>
#include <spawn.h>
#include <string>
#include <sys/file.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>
#include <vector>

#include "harness/io/dataset_names.h"
#include "harness/io/files.h"
#include "harness/io/progress.h"
#include "harness/sweep/sweep_internal.h"

extern char** environ;

namespace maorl {
namespace sweep {
namespace {

using Clock = std::chrono::steady_clock;

// Starts `binary args...` with stdin from /dev/null and stdout and stderr
// appended to log_path (a resumed run keeps the log of its first part).
Status spawn_run(const std::string& binary, const std::vector<std::string>& args, const std::string& log_path, pid_t* pid) {
  std::vector<std::string> full{binary};
  full.insert(full.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& arg : full) argv.push_back(arg.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 1, log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  // MAORL_SWEEP_PID makes the run die with this process (harness/cli/main.cpp),
  // so a sweep killed by SIGKILL leaves no orphan writing into a folder
  // that its rerun resumes.
  std::vector<std::string> environment{"MAORL_SWEEP_PID=" + std::to_string((long long)::getpid())};
  for (char** e = environ; *e != nullptr; ++e) {
    if (std::strncmp(*e, "MAORL_SWEEP_PID=", 16) != 0) environment.push_back(*e);
  }
  std::vector<char*> envp;
  for (std::string& e : environment) envp.push_back(e.data());
  envp.push_back(nullptr);
  const int error = posix_spawn(pid, binary.c_str(), &actions, nullptr, argv.data(), envp.data());
  posix_spawn_file_actions_destroy(&actions);
  if (error != 0) return Status::error("cannot start '%s': %s", binary.c_str(), std::strerror(error));
  return Status::ok();
}

// Set by SIGINT/SIGTERM: the sweep stops its runs (they continue on the next
// sweep from their latest snapshot) instead of leaving them orphaned.
volatile std::sig_atomic_t g_stop_signal = 0;

void on_stop_signal(int signal_number) { g_stop_signal = signal_number; }

struct RunningRun {
  pid_t pid;
  size_t run;
  Clock::time_point started;
};

struct Progress {
  size_t total = 0;
  size_t done = 0;  // finished now or before (skipped), or failed
  size_t skipped = 0;
  size_t failed = 0;
  Clock::time_point started;
  ProgressReporter* reporter = nullptr;
};

// The sweep's status: counts, elapsed, and the ETA from the runs this
// sweep has completed (skipped ones took no time). With an event: when stderr
// is not a terminal, one line with the event at its end, as before; on a
// terminal the event is a line of its own above the status line.
void print_progress(const Progress& progress, size_t running, const char* event) {
  const double elapsed = std::chrono::duration<double>(Clock::now() - progress.started).count();
  char status[512];
  std::snprintf(status, sizeof(status), "maorl sweep: %zu/%zu done (%zu skipped), %zu running, %zu failed, elapsed %s, %s",
                progress.done, progress.total, progress.skipped, running, progress.failed, format_duration(elapsed).c_str(),
                eta_text(elapsed, (double)(progress.done - progress.skipped), (double)(progress.total - progress.done)).c_str());
  if (progress.reporter->terminal()) {
    const std::string text = status;
    if (event[0] != '\0') {
      progress.reporter->line(std::string("maorl sweep: ") + event, &text);
    } else {
      progress.reporter->status(text);
    }
  } else {
    progress.reporter->status(std::string(status) + (event[0] != '\0' ? "  " : "") + event);
  }
}

void sleep_milliseconds(long milliseconds) {
  timespec pause{milliseconds / 1000, (milliseconds % 1000) * 1000000L};
  while (::nanosleep(&pause, &pause) != 0 && errno == EINTR) {
  }
}

// A run that failed because a write found the disk full (ENOSPC, or EFBIG
// under a file-size limit): its last log line, else empty.
std::string disk_full_line(const std::string& log_path) {
  FILE* f = std::fopen(log_path.c_str(), "rb");
  if (f == nullptr) return "";
  char line[1024];
  std::string found;
  while (std::fgets(line, sizeof(line), f) != nullptr) {
    if (std::strstr(line, "No space left on device") != nullptr || std::strstr(line, "File too large") != nullptr ||
        std::strstr(line, "disk full") != nullptr) {
      found = line;
    }
  }
  std::fclose(f);
  while (!found.empty() && (found.back() == '\n' || found.back() == '\r')) found.pop_back();
  return found;
}

// Why a run's process did not count as finished.
std::string failure_reason(int wait_status) {
  char reason[64];
  if (WIFEXITED(wait_status) && WEXITSTATUS(wait_status) != 0) {
    std::snprintf(reason, sizeof(reason), "exit status %d", WEXITSTATUS(wait_status));
  } else if (WIFSIGNALED(wait_status)) {
    std::snprintf(reason, sizeof(reason), "killed by signal %d", WTERMSIG(wait_status));
  } else {
    std::snprintf(reason, sizeof(reason), "exit status 0 but no summary.json with a state hash");
  }
  return reason;
}

// The job loop: the queue of runs to start, the runs going, and the failures
// execute_runs lists at the end. Each step of the loop is one method.
class Scheduler {
 public:
  Scheduler(const SweepOptions& options, const std::vector<RunSpec>& runs, const std::vector<FolderInspection>& folders,
            const std::string& binary, std::string* disk_full)
      : options_(options),
        runs_(runs),
        folders_(folders),
        binary_(binary),
        disk_full_(disk_full),
        reporter_(stderr, ProgressReporter::stream_is_terminal(stderr)) {
    progress_.total = runs.size();
    progress_.started = Clock::now();
    progress_.reporter = &reporter_;
    // On a terminal the elapsed time ticks every second; a log gets a line every 30 s.
    report_every_ = reporter_.terminal() ? 1.0 : 30.0;
    for (size_t i = 0; i < runs.size(); ++i) {
      if (folders[i].state == FolderState::kFinished) {
        ++progress_.done;
        ++progress_.skipped;
      } else {
        queue_.push_back(i);
      }
    }
    last_report_ = Clock::now();
    last_prune_ = Clock::now();
  }
  Scheduler(const Scheduler&) = delete;
  Scheduler& operator=(const Scheduler&) = delete;

  size_t run_all() {
    print_progress(progress_, 0, progress_.skipped > 0 ? "(finished runs are skipped)" : "");
    std::signal(SIGINT, on_stop_signal);
    std::signal(SIGTERM, on_stop_signal);
    while (next_ < queue_.size() || !running_.empty()) {
      stop_on_signal();
      while (next_ < queue_.size() && (int64_t)running_.size() < options_.jobs) start_run(queue_[next_++]);
      if (running_.empty()) continue;
      int wait_status = 0;
      const pid_t pid = ::waitpid(-1, &wait_status, WNOHANG);
      if (pid == 0 || (pid < 0 && errno == EINTR)) {
        wait_a_moment();
        continue;
      }
      if (pid < 0) {
        lose_running();
        break;
      }
      finish_run(pid, wait_status);
    }
    reporter_.finish();
    for (const std::string& failure : failures_) std::fprintf(stderr, "maorl sweep: failed run %s\n", failure.c_str());
    std::signal(SIGINT, SIG_DFL);
    std::signal(SIGTERM, SIG_DFL);
    return progress_.failed;
  }

 private:
  // The first SIGINT/SIGTERM: start nothing more and pass it on to the runs.
  void stop_on_signal() {
    if (g_stop_signal == 0 || stopping_) return;
    stopping_ = true;
    next_ = queue_.size();
    for (const RunningRun& r : running_) ::kill(r.pid, SIGTERM);
    char stop_line[160];
    std::snprintf(stop_line, sizeof(stop_line), "maorl sweep: stopping %zu runs (signal %d); rerun the sweep to continue them",
                  running_.size(), (int)g_stop_signal);
    reporter_.line(stop_line);
  }

  // Starts, resumes or restarts one run as its folder says; a run that cannot
  // be started is a failure, and the loop goes on with the next.
  void start_run(size_t index) {
    const RunSpec& run = runs_[index];
    const FolderInspection& folder = folders_[index];
    std::string event;
    std::vector<std::string> args;
    Status status = Status::ok();
    if (folder.state == FolderState::kResume) {
      args = {"resume", folder.latest_snapshot};
      event = "resume " + run.name + " from " + folder.latest_snapshot.substr(folder.latest_snapshot.find_last_of('/') + 1);
    } else {
      if (folder.state == FolderState::kRestart) {
        std::string moved_to;
        status = move_aside(run.dir, &moved_to);
        event = "restart " + run.name + " (no snapshot; partial run kept in " + moved_to + ")";
      } else {
        event = "start " + run.name;
      }
      args = run.args;
    }
    pid_t pid = -1;
    if (status.is_ok()) status = make_dirs(run.dir);
    if (status.is_ok()) status = spawn_run(binary_, args, run.dir + "/log.txt", &pid);
    if (!status.is_ok()) {
      ++progress_.done;
      ++progress_.failed;
      failures_.push_back(run.name + ": " + status.message());
      print_progress(progress_, running_.size(), ("FAILED to start " + run.name + ": " + status.message()).c_str());
      return;
    }
    running_.push_back({pid, index, Clock::now()});
    print_progress(progress_, running_.size(), event.c_str());
    last_report_ = Clock::now();
  }

  // No run has ended: poll rather than block so the progress line keeps
  // coming during long runs, and prune the running runs' snapshots.
  void wait_a_moment() {
    sleep_milliseconds(100);
    if (std::chrono::duration<double>(Clock::now() - last_prune_).count() >= 5.0) {
      for (const RunningRun& r : running_) prune_snapshots(runs_[r.run].dir, options_.keep_snapshots);
      last_prune_ = Clock::now();
    }
    if (std::chrono::duration<double>(Clock::now() - last_report_).count() >= report_every_) {
      print_progress(progress_, running_.size(), "");
      last_report_ = Clock::now();
    }
  }

  // No children left although some are listed: nothing more will report.
  void lose_running() {
    for (const RunningRun& lost : running_) failures_.push_back(runs_[lost.run].name + ": lost track of its process");
    progress_.failed += running_.size();
    progress_.done += running_.size();
    running_.clear();
  }

  // A run's process ended: finished if it exited 0 and left a summary with a
  // state hash, else a failure (and, on a full disk, the last one started).
  void finish_run(pid_t pid, int wait_status) {
    size_t slot = 0;
    while (slot < running_.size() && running_[slot].pid != pid) ++slot;
    if (slot == running_.size()) return;  // not one of ours
    const RunningRun finished = running_[slot];
    running_.erase(running_.begin() + (long)slot);
    const RunSpec& run = runs_[finished.run];
    const double seconds = std::chrono::duration<double>(Clock::now() - finished.started).count();
    const FolderInspection after = inspect_run_folder(run.dir);
    char event[1024];
    ++progress_.done;
    if (WIFEXITED(wait_status) && WEXITSTATUS(wait_status) == 0 && after.state == FolderState::kFinished) {
      prune_snapshots(run.dir, options_.keep_snapshots);
      std::snprintf(event, sizeof(event), "finished %s in %.1fs, state_hash=%s", run.name.c_str(), seconds, after.state_hash.c_str());
    } else {
      ++progress_.failed;
      const std::string reason = failure_reason(wait_status);
      std::snprintf(event, sizeof(event), "FAILED %s (%s); log: %s/log.txt", run.name.c_str(), reason.c_str(), run.dir.c_str());
      failures_.push_back(run.name + " (" + reason + "); log: " + run.dir + "/log.txt");
      // Every later write would fail the same way: start nothing more.
      const std::string full = disk_full_line(run.dir + "/log.txt");
      if (!full.empty() && disk_full_->empty()) {
        *disk_full_ = run.name + ": " + full;
        next_ = queue_.size();
      }
    }
    print_progress(progress_, running_.size(), event);
    last_report_ = Clock::now();
  }

  const SweepOptions& options_;
  const std::vector<RunSpec>& runs_;
  const std::vector<FolderInspection>& folders_;
  const std::string& binary_;
  std::string* disk_full_;
  ProgressReporter reporter_;
  Progress progress_;
  double report_every_ = 30.0;
  std::vector<size_t> queue_;  // the runs to start (all but the finished), in grid order
  size_t next_ = 0;            // queue_[next_] starts next
  std::vector<RunningRun> running_;
  std::vector<std::string> failures_;
  Clock::time_point last_report_;
  Clock::time_point last_prune_;
  bool stopping_ = false;
};

}  // namespace

std::string self_binary() {
  char path[PATH_MAX];
  const ssize_t n = ::readlink("/proc/self/exe", path, sizeof(path) - 1);
  if (n <= 0) return "";
  path[n] = '\0';
  return path;
}

Status lock_sweep_folders(const SweepOptions& options, const std::vector<SubSweep>& subs) {
  // Two sweeps starting the same run in one folder would interleave their
  // files; the locks are released when this process exits, so their file
  // descriptors are left open on purpose. A variants sweep also takes each
  // variant folder's lock, which is the lock a sweep run by hand with
  // --out OUT/<variant> takes.
  std::vector<std::string> lock_dirs{options.out_dir};
  if (!options.variants_path.empty()) {
    for (const SubSweep& sub : subs) lock_dirs.push_back(sub.options.out_dir);
  }
  for (const std::string& dir : lock_dirs) {
    const std::string lock_path = dir + "/.sweep.lock";
    const int lock = ::open(lock_path.c_str(), O_WRONLY | O_CREAT | O_CLOEXEC, 0644);
    if (lock < 0 || ::flock(lock, LOCK_EX | LOCK_NB) != 0) {
      return Status::error("another maorl sweep is running in '%s' (lock file %s)", dir.c_str(), lock_path.c_str());
    }
  }
  return Status::ok();
}

size_t execute_runs(const SweepOptions& options, const std::vector<RunSpec>& runs, const std::vector<FolderInspection>& folders,
                    const std::string& binary, std::string* disk_full) {
  Scheduler scheduler(options, runs, folders, binary, disk_full);
  return scheduler.run_all();
}

int stop_signal() { return (int)g_stop_signal; }

std::string dataset_suite_dir(const SweepOptions& options) { return options.out_dir + "/datasets"; }

Status write_dataset_suite(const SweepOptions& options, const std::string& binary) {
  std::vector<std::string> names;
  for (const std::string& name : options.datasets) {
    if (dataset_name_is_file(name.c_str())) names.push_back(name);
  }
  if (names.empty()) return Status::ok();
  const std::string suite = dataset_suite_dir(options);
  MAORL_TRY(make_dirs(suite));
  std::string envs, list;
  for (const std::string& env : options.envs) envs += (envs.empty() ? "" : ",") + env;
  for (const std::string& name : names) list += (list.empty() ? "" : ",") + name;
  const std::string log = suite + "/suite.log";
  pid_t pid = 0;
  MAORL_TRY(spawn_run(binary, {"dataset", "suite", "--envs", envs, "--names", list, "--out", suite}, log, &pid));
  int wait_status = 0;
  while (::waitpid(pid, &wait_status, 0) < 0) {
    if (errno != EINTR) return Status::error("waiting for the dataset suite's process: %s", std::strerror(errno));
  }
  if (!WIFEXITED(wait_status) || WEXITSTATUS(wait_status) != 0) {
    return Status::error("writing the dataset suite into '%s' failed; its log is %s", suite.c_str(), log.c_str());
  }
  return Status::ok();
}

}  // namespace sweep
}  // namespace maorl
