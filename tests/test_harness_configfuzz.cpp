// The configuration-space fuzzer (issue 16, docs/reliability.md "Config-space
// fuzzing"). Every key, type and range comes from the binding table
// (bind_run_config); each case is a `maorl run` (or `maorl plan`) child
// process with a time limit, and must either succeed or be refused with
// exactly one `maorl: error:` line and exit code 1 or 2: never a signal, an
// assertion or a hang. Deterministic from MAORL_CONFIG_FUZZ_SEED.
//
// Cases: every key at and near both edges of its range, just outside them,
// in the middle and as malformed text, for agents that read it (all five in
// campaign mode); random pairs of such values; random full configurations.
// A run must be short (1-2 episodes on a small map), so keys that only cost
// time (episodes, max_steps, epochs, iterations, widths) are run up to a
// work cap; above it the case is a `maorl plan` (validation and the memory
// plan, no training), unless its plan exceeds the children's memory limit,
// in which case the run itself must be refused naming the plan's largest
// component. Memory-sized keys (capacities, lengthscale) need no cap: the
// memory budget refuses them before anything is allocated.
//
// Environment: MAORL_CONFIG_FUZZ_SEED (16), MAORL_CONFIG_FUZZ_MODE (ctest |
// campaign), MAORL_CONFIG_FUZZ_PAIRS, MAORL_CONFIG_FUZZ_RANDOM (case counts),
// MAORL_CONFIG_FUZZ_JOBS (2), MAORL_CONFIG_FUZZ_TIMEOUT (seconds per case, 180).
#include <gtest/gtest.h>

#include <fcntl.h>
#include <ftw.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <string>
#include <vector>

#include "core/rng.h"
#include "harness/engine/engine.h"
#include "harness/engine/memory_budget.h"
#include "harness/engine/run_config.h"
#include "harness_test_util.h"

namespace maorl {
namespace {

constexpr const char* kAgents[] = {"online", "offline", "gradalign", "nsa", "mborl"};
constexpr int kAgentCount = 5;
constexpr int64_t kChildMemoryLimitMib = 256;

int64_t env_int(const char* name, int64_t fallback) {
  const char* text = std::getenv(name);
  return text != nullptr && text[0] != '\0' ? std::atoll(text) : fallback;
}

// Time-only keys: the largest value a fuzz *run* may use (above: a plan case).
const std::map<std::string, double>& work_caps() {
  static const std::map<std::string, double> caps = {
      {"run.episodes", 2},         {"env.max_steps", 120},         {"sngp.epochs", 4},
      {"sngp.features", 256},      {"sngp.hidden", 128},           {"dqn.hidden", 128},
      {"dqn.batch_size", 512},     {"align.iterations", 10},       {"align.solve_iterations_max", 50},
      {"sngp.batch_size", 4096},
  };
  return caps;
}

struct Key {
  std::string name;  // table.key
  std::string table;
  ConfigType type;
  double lo, hi;
  std::vector<std::string> choices;
};

std::vector<Key> keys_from_binding_table() {
  RunConfig config;
  RunConfigBindings bindings;
  bind_run_config(&config, &bindings);
  std::vector<Key> keys;
  for (int i = 0; i < bindings.count; ++i) {
    const ConfigBinding& b = bindings.items[i];
    Key k{std::string(b.table) + "." + b.key, b.table, b.type, b.min_value, b.max_value, {}};
    if (b.choices != nullptr) {
      for (const char* const* c = b.choices; *c != nullptr; ++c) k.choices.push_back(*c);
    }
    keys.push_back(k);
  }
  return keys;
}

std::string format_number(double v, bool integer) {
  char text[64];
  if (integer) {
    std::snprintf(text, sizeof(text), "%.0f", v);
  } else {
    std::snprintf(text, sizeof(text), "%.17g", v);
  }
  return text;
}

struct Files {
  std::string root, small_map, bad_map, garbage;
};

// Values at and near the edges, just outside, the middle, and malformed text.
std::vector<std::string> edge_values(const Key& k, const Files& files) {
  switch (k.type) {
    case ConfigType::Int32:
    case ConfigType::Int64: {
      const double lo = k.lo, hi = k.hi;
      std::vector<std::string> v = {format_number(lo, true), format_number(lo + 1, true), format_number(lo + 2, true),
                                    format_number(hi - 1, true), format_number(hi, true),
                                    format_number(std::floor((lo + hi) / 2), true), format_number(lo - 1, true),
                                    format_number(hi + 1, true), "abc", "1.5", "99999999999999999999999"};
      return v;
    }
    case ConfigType::Double:
    case ConfigType::Float: {
      const double lo = k.lo, hi = k.hi;
      const double mid = lo > 0 ? std::sqrt(lo * hi) : (lo + hi) / 2;
      return {format_number(lo, false),
              format_number(std::nextafter(lo, hi), false),
              format_number(lo + (hi - lo) * 1e-3, false),
              format_number(hi - (hi - lo) * 1e-3, false),
              format_number(std::nextafter(hi, lo), false),
              format_number(hi, false),
              format_number(mid, false),
              format_number(lo - std::fabs(lo) * 1e-6 - 1e-12, false),
              format_number(hi + std::fabs(hi) * 1e-6 + 1e-12, false),
              "nan",
              "-inf",
              "1e-400",
              "x1"};
    }
    case ConfigType::Bool: return {"true", "false", "1", "yes"};
    case ConfigType::Choice: {
      std::vector<std::string> v = k.choices;
      v.push_back("bogus");
      v.push_back("");
      v.push_back("gr\xe4" "dalign");  // not UTF-8
      return v;
    }
    case ConfigType::String:
      if (k.name == "run.env") return {"v0", "v1", files.small_map, files.bad_map, files.root + "/missing.txt", "", "\xff"};
      return {"", files.root + "/missing.snap", files.garbage, files.small_map, "m\xe9.snap"};
  }
  return {};
}

// Agents that read a key's table (campaign mode: all of them).
std::vector<std::string> agents_reading(const Key& k) {
  if (k.table == "align") return {"gradalign"};
  if (k.table == "nsa") return {"nsa"};
  if (k.table == "sngp") return {"gradalign", "mborl", "nsa"};
  if (k.table == "dataset") return {"offline", "gradalign", "nsa", "mborl"};
  return {"online", "offline", "gradalign", "nsa", "mborl"};
}

struct Case {
  std::string label;
  std::string agent;
  std::vector<std::pair<std::string, std::string>> sets;  // key, value
  int episodes = 1;
  // Filled by classify():
  bool plan_only = false;
  bool expect_budget_refusal = false;
  std::string largest_component;
  bool expect_refusal = false;
};

std::vector<std::string> case_args(const Case& c, const Files& files, const std::string& out_dir, bool plan) {
  std::vector<std::string> args = {plan ? "plan" : "run", "--env", files.small_map, "--agent", c.agent, "--episodes",
                                   std::to_string(c.episodes)};
  // The short-run base (every case may override it).
  const char* base[] = {"env.max_steps=60", "sngp.epochs=2", "sngp.features=64", "sngp.hidden=32",
                        "dqn.replay_capacity=500", "align.ring_capacity=500", "nsa.queue_capacity=500"};
  for (const char* b : base) args.insert(args.end(), {"--set", b});
  if (c.agent == std::string("nsa")) args.insert(args.end(), {"--set", "nsa.rollout_mdp=learned"});
  for (const auto& [key, value] : c.sets) args.insert(args.end(), {"--set", key + "=" + value});
  if (!plan) args.insert(args.end(), {"--out", out_dir});
  return args;
}

bool above_work_cap(const Case& c) {
  for (const auto& [key, value] : c.sets) {
    const auto cap = work_caps().find(key);
    if (cap == work_caps().end()) continue;
    char* end = nullptr;
    const double v = std::strtod(value.c_str(), &end);
    if (end != value.c_str() && v > cap->second) return true;
  }
  return false;
}

// Decides, in process, what the child must do: the command line parser and
// engine_plan are the ones the binary uses.
void classify(Case& c, const Files& files) {
  std::vector<std::string> args = case_args(c, files, files.root + "/unused", false);
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  RunCommandLine cl;
  const Status parsed = parse_run_command_line((int)args.size(), argv.data(), "run", &cl);
  if (!parsed.is_ok()) {
    c.expect_refusal = true;
    return;
  }
  if (!above_work_cap(c)) return;
  MemoryPlan plan;
  if (!engine_plan(cl.config, &plan).is_ok()) {
    c.expect_refusal = true;
    return;
  }
  if (plan.total_bytes() > kChildMemoryLimitMib << 20) {
    c.expect_budget_refusal = true;
    int largest = 0;
    for (int i = 1; i < plan.count(); ++i) {
      if (plan.entry(i).bytes > plan.entry(largest).bytes) largest = i;
    }
    c.largest_component = plan.entry(largest).component;
    return;
  }
  c.plan_only = true;
}

std::string shell_line(const std::vector<std::string>& args) {
  std::string line = std::string(MAORL_BINARY_DIR) + "/harness/maorl";
  for (const std::string& a : args) line += " '" + a + "'";
  return line;
}

int remove_entry(const char* path, const struct stat*, int, struct FTW*) { return ::remove(path); }
void remove_tree(const std::string& path) { ::nftw(path.c_str(), remove_entry, 16, FTW_DEPTH | FTW_PHYS); }

std::string read_file(const std::string& path) { return testing::read_text(path); }

void write_file(const std::string& path, const std::string& text) {
  FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) std::abort();
  std::fwrite(text.data(), 1, text.size(), f);
  std::fclose(f);
}

struct Running {
  pid_t pid;
  size_t index;
  std::chrono::steady_clock::time_point started;
  std::string dir;
  bool plan;
};

struct Outcome {
  int runs = 0, plans = 0, ok = 0, refused = 0, budget_refusals = 0;
  std::vector<std::string> failures;
  std::map<std::string, int> refusal_classes;  // first words of the message
  std::map<std::string, std::string> refusal_example;
};

std::string refusal_class(const std::string& line) {
  // "maorl: error: --set: run.episodes = 0 is out of range" -> "out of range"
  static const char* kinds[] = {"dqn.gamma = 0", "out of range", "expects an integer", "expects a number", "must be an integer",
                                "finite number", "expects true or false", "is not one of", "not valid UTF-8",
                                "memory plan", "map", "model", "cannot open", "must not exceed", "below the model",
                                "ood_capacity", "is too long", "numeric fault", "align:", "nsa", "SNGP"};
  for (const char* k : kinds) {
    if (line.find(k) != std::string::npos) return k;
  }
  return "other: " + line.substr(0, 120);
}

void check_result(const Case& c, const std::string& command, int status, bool timed_out, const std::string& output,
                  Outcome* outcome) {
  auto fail = [&](const std::string& why) {
    outcome->failures.push_back(c.label + ": " + why + "\n    " + command + "\n    " + output.substr(0, 600));
  };
  if (timed_out) return fail("no exit within the time limit (hang?)");
  if (WIFSIGNALED(status)) return fail("killed by signal " + std::to_string(WTERMSIG(status)));
  if (!WIFEXITED(status)) return fail("did not exit");
  const int code = WEXITSTATUS(status);
  int error_lines = 0;
  std::string error_line;
  size_t start = 0;
  while (start < output.size()) {
    size_t end = output.find('\n', start);
    if (end == std::string::npos) end = output.size();
    const std::string line = output.substr(start, end - start);
    if (line.find("maorl: error:") != std::string::npos) {
      ++error_lines;
      error_line = line;
    }
    start = end + 1;
  }
  if (output.find("assertion") != std::string::npos) return fail("an assertion message");
  if (code == 0) {
    if (error_lines != 0) return fail("exit 0 with an error line");
    if (c.expect_refusal || c.expect_budget_refusal) return fail("ran, but the in-process parser/plan refused it");
    outcome->ok += 1;
    return;
  }
  if (code != 1 && code != 2) return fail("exit code " + std::to_string(code));
  if (error_lines != 1) return fail(std::to_string(error_lines) + " error lines");
  if (c.expect_budget_refusal) {
    if (error_line.find("memory plan") == std::string::npos ||
        error_line.find("'" + c.largest_component + "'") == std::string::npos) {
      return fail("expected the memory-budget refusal naming '" + c.largest_component + "'");
    }
    outcome->budget_refusals += 1;
  }
  outcome->refused += 1;
  const std::string kind = refusal_class(error_line);
  if (outcome->refusal_classes[kind]++ == 0) outcome->refusal_example[kind] = error_line.substr(0, 240);
}

Outcome run_cases(std::vector<Case>& cases, const Files& files, int jobs, double timeout_seconds) {
  Outcome outcome;
  for (Case& c : cases) classify(c, files);
  std::vector<Running> running;
  size_t next = 0;
  while (next < cases.size() || !running.empty()) {
    while (next < cases.size() && (int)running.size() < jobs) {
      const Case& c = cases[next];
      const std::string dir = files.root + "/case_" + std::to_string(next);
      ::mkdir(dir.c_str(), 0755);
      const std::vector<std::string> args = case_args(c, files, dir + "/run", c.plan_only);
      const std::string binary = std::string(MAORL_BINARY_DIR) + "/harness/maorl";
      const std::string log = dir + "/output.txt";
      const pid_t pid = fork();
      if (pid == 0) {
        const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
        dup2(fd, 1);
        dup2(fd, 2);
        setenv(kMemoryLimitVariable, std::to_string(kChildMemoryLimitMib).c_str(), 1);
        std::vector<char*> argv;
        argv.push_back(const_cast<char*>(binary.c_str()));
        for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
        argv.push_back(nullptr);
        execv(binary.c_str(), argv.data());
        _exit(127);
      }
      running.push_back({pid, next, std::chrono::steady_clock::now(), dir, c.plan_only});
      ++next;
    }
    bool reaped = false;
    for (size_t i = 0; i < running.size(); ++i) {
      Running& r = running[i];
      int status = 0;
      bool timed_out = false;
      pid_t done = waitpid(r.pid, &status, WNOHANG);
      if (done == 0) {
        const double age = std::chrono::duration<double>(std::chrono::steady_clock::now() - r.started).count();
        if (age < timeout_seconds) continue;
        kill(r.pid, SIGKILL);
        waitpid(r.pid, &status, 0);
        timed_out = true;
      }
      const Case& c = cases[r.index];
      const std::vector<std::string> args = case_args(c, files, r.dir + "/run", r.plan);
      check_result(c, shell_line(args), status, timed_out, read_file(r.dir + "/output.txt"), &outcome);
      if (r.plan) {
        outcome.plans += 1;
      } else {
        outcome.runs += 1;
      }
      remove_tree(r.dir);
      if ((outcome.runs + outcome.plans) % 500 == 0) {
        std::printf("config fuzz: %d of %zu cases, %zu failures so far\n", outcome.runs + outcome.plans, cases.size(),
                    outcome.failures.size());
        std::fflush(stdout);
      }
      running.erase(running.begin() + (long)i);
      reaped = true;
      break;
    }
    if (!reaped) usleep(5000);
  }
  return outcome;
}

Files make_files() {
  Files f;
  f.root = testing::temp_dir("configfuzz");
  // A 7 x 5 room with one lava cell: the dataset, K_YY and the SNGP fit are
  // small, so a gradalign case runs in a fraction of a second.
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
  f.small_map = f.root + "/small.txt";
  write_file(f.small_map, map);
  f.bad_map = f.root + "/bad.txt";
  write_file(f.bad_map, map.substr(0, 100) + "X\n");
  f.garbage = f.root + "/garbage.snap";
  write_file(f.garbage, "MAORLSNP this is not a snapshot");
  return f;
}

std::vector<Case> build_cases(const std::vector<Key>& keys, const Files& files, bool campaign, uint64_t seed,
                              int64_t pairs, int64_t randoms) {
  std::vector<Case> cases;
  Rng rng = Rng::from_stream(seed, "config-fuzz");
  // Singles.
  int rotation = 0;
  for (const Key& k : keys) {
    const std::vector<std::string> values = edge_values(k, files);
    const std::vector<std::string> readers = campaign ? std::vector<std::string>(kAgents, kAgents + kAgentCount) : agents_reading(k);
    for (size_t v = 0; v < values.size(); ++v) {
      std::vector<std::string> agents;
      if (campaign) {
        agents = readers;
      } else {
        agents = {readers[(size_t)(rotation++) % readers.size()]};
      }
      for (const std::string& agent : agents) {
        Case c;
        c.label = "single " + k.name + "=" + values[v] + " agent " + agent;
        c.agent = agent;
        c.sets = {{k.name, values[v]}};
        c.episodes = 1 + (int)((v + (size_t)rotation) % 2);
        cases.push_back(c);
      }
    }
  }
  // Random pairs of edge values.
  for (int64_t i = 0; i < pairs; ++i) {
    const Key& a = keys[(size_t)rng.uniform_int((int32_t)keys.size())];
    const Key& b = keys[(size_t)rng.uniform_int((int32_t)keys.size())];
    const std::vector<std::string> va = edge_values(a, files), vb = edge_values(b, files);
    Case c;
    c.agent = kAgents[rng.uniform_int(kAgentCount)];
    c.sets = {{a.name, va[(size_t)rng.uniform_int((int32_t)va.size())]}, {b.name, vb[(size_t)rng.uniform_int((int32_t)vb.size())]}};
    c.label = "pair " + c.sets[0].first + "=" + c.sets[0].second + " " + c.sets[1].first + "=" + c.sets[1].second + " agent " + c.agent;
    c.episodes = 1 + rng.uniform_int(2);
    cases.push_back(c);
  }
  // Random full configurations: every key in range (log-uniform over wide
  // positive ranges), work keys within their caps.
  for (int64_t i = 0; i < randoms; ++i) {
    Case c;
    c.agent = kAgents[rng.uniform_int(kAgentCount)];
    c.episodes = 1 + rng.uniform_int(2);
    for (const Key& k : keys) {
      if (k.name == "run.agent" || k.name == "run.episodes") continue;
      if (k.name == "run.env") {
        const char* envs[] = {"v0", "v1", nullptr};
        envs[2] = files.small_map.c_str();
        c.sets.push_back({k.name, envs[rng.uniform_int(3)]});
        continue;
      }
      if (k.name == "sngp.model_path") continue;
      double hi = k.hi;
      const auto cap = work_caps().find(k.name);
      if (cap != work_caps().end()) hi = std::min(hi, cap->second);
      if (k.name == "env.max_steps" || k.name.find("capacity") != std::string::npos) hi = std::min(hi, 3000.0);
      std::string value;
      switch (k.type) {
        case ConfigType::Bool: value = rng.uniform_int(2) ? "true" : "false"; break;
        case ConfigType::Choice: value = k.choices[(size_t)rng.uniform_int((int32_t)k.choices.size())]; break;
        case ConfigType::String: continue;
        default: {
          const double u = rng.uniform_double();
          double v = k.lo > 0 && hi / k.lo > 1e3 ? k.lo * std::pow(hi / k.lo, u) : k.lo + (hi - k.lo) * u;
          const bool integer = k.type == ConfigType::Int32 || k.type == ConfigType::Int64;
          if (integer) v = std::floor(v);
          value = format_number(std::min(std::max(v, k.lo), hi), integer);
        }
      }
      c.sets.push_back({k.name, value});
    }
    c.label = "random full configuration " + std::to_string(i) + " agent " + c.agent;
    cases.push_back(c);
  }
  return cases;
}

TEST(ConfigFuzz, EveryConfigurationRunsOrIsRefusedWithOneLine) {
  const bool campaign = std::getenv("MAORL_CONFIG_FUZZ_MODE") != nullptr &&
                        std::strcmp(std::getenv("MAORL_CONFIG_FUZZ_MODE"), "campaign") == 0;
  const uint64_t seed = (uint64_t)env_int("MAORL_CONFIG_FUZZ_SEED", 16);
  const int64_t pairs = env_int("MAORL_CONFIG_FUZZ_PAIRS", campaign ? 600 : 60);
  const int64_t randoms = env_int("MAORL_CONFIG_FUZZ_RANDOM", campaign ? 300 : 30);
  const int jobs = (int)env_int("MAORL_CONFIG_FUZZ_JOBS", 2);
  const double timeout_seconds = (double)env_int("MAORL_CONFIG_FUZZ_TIMEOUT", 180);

  const std::vector<Key> keys = keys_from_binding_table();
  ASSERT_GT(keys.size(), 60u);
  const Files files = make_files();
  std::vector<Case> cases = build_cases(keys, files, campaign, seed, pairs, randoms);
  const auto started = std::chrono::steady_clock::now();
  const Outcome outcome = run_cases(cases, files, jobs, timeout_seconds);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();

  std::printf("config fuzz (%s, seed %llu): %zu cases (%d runs, %d plans) in %.0f s: %d ran, %d refused (%d by the "
              "memory budget), %zu failures\n",
              campaign ? "campaign" : "ctest", (unsigned long long)seed, cases.size(), outcome.runs, outcome.plans,
              seconds, outcome.ok, outcome.refused, outcome.budget_refusals, outcome.failures.size());
  for (const auto& [kind, count] : outcome.refusal_classes) {
    std::printf("  refused: %-24s %5d  e.g. %s\n", kind.c_str(), count, outcome.refusal_example.at(kind).c_str());
  }
  for (const std::string& f : outcome.failures) ADD_FAILURE() << f;
  EXPECT_GT(outcome.ok, 0);
  EXPECT_GT(outcome.budget_refusals, 0) << "no case reached the memory budget";
  remove_tree(files.root);
}

TEST(ConfigFuzz, MemoryBudgetRefusesBeforeAllocatingAndNamesTheLargestComponent) {
  RunConfig config = testing::make_config("v0", "gradalign", 0, 1);
  config.sngp.features = 8192;
  config.sngp.hidden = 4096;
  MemoryPlan plan;
  ASSERT_TRUE(engine_plan(config, &plan).is_ok());
  ASSERT_GT(plan.bytes_for("model"), 1000ll << 20) << "the plan the refusal is about";
  setenv(kMemoryLimitVariable, "512", 1);
  auto engine = std::make_unique<Engine>();
  const Status status = engine_init(config, true, engine.get());
  unsetenv(kMemoryLimitVariable);
  ASSERT_FALSE(status.is_ok());
  EXPECT_NE(std::strstr(status.message(), "largest component is 'model'"), nullptr) << status.message();
  EXPECT_NE(std::strstr(status.message(), "sngp.features"), nullptr) << status.message();
  // Nothing was allocated: every arena is still empty.
  EXPECT_EQ(engine->arenas.model.budget_bytes(), 0);
  EXPECT_EQ(engine->arenas.run.budget_bytes(), 0);

  // The CLI: one line, exit 1, no run folder; `maorl plan` says so and exits 0.
  const std::string dir = testing::temp_dir("budget");
  const testing::CommandResult r = testing::run_maorl("run --set sngp.features=8192 --set sngp.hidden=4096 --memory-limit 512 --out " + dir + "/run");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("maorl: error: the memory plan needs"), std::string::npos) << r.output;
  struct stat info;
  EXPECT_NE(::stat((dir + "/run").c_str(), &info), 0);
  const testing::CommandResult p = testing::run_maorl("plan --set sngp.features=8192 --set sngp.hidden=4096 --memory-limit 512");
  EXPECT_EQ(p.exit_code, 0) << p.output;
  EXPECT_NE(p.output.find("within_limit=no"), std::string::npos) << p.output;
  const testing::CommandResult bad = testing::run_maorl("plan --memory-limit 0");
  EXPECT_EQ(bad.exit_code, 2) << bad.output;
}

}  // namespace
}  // namespace maorl
