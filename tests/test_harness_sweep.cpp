// maorl sweep: the grid of runs as processes, the final-performance table,
// resumption of finished and interrupted runs, argument errors, and the
// Slurm job array (text checks, `bash -n`, and one array task run locally).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <dirent.h>
#include <string>
#include <sys/stat.h>
#include <vector>

#include "tests/harness_test_util.h"

namespace maorl::testing {
namespace {

const char* kGrid = "--envs v0 --agents online,offline --seeds 0-1 --episodes 2 --jobs 2";
const char* kRuns[] = {"v0-online-seed0", "v0-online-seed1", "v0-offline-seed0", "v0-offline-seed1"};

bool exists(const std::string& path) {
  struct stat info;
  return ::stat(path.c_str(), &info) == 0;
}

std::vector<std::string> split(const std::string& text, char separator) {
  std::vector<std::string> parts(1);
  for (char c : text) {
    if (c == separator) {
      parts.emplace_back();
    } else {
      parts.back().push_back(c);
    }
  }
  if (!parts.empty() && parts.back().empty()) parts.pop_back();
  return parts;
}

std::string json_field(const std::string& json, const std::string& key) {
  const std::string needle = "\"" + key + "\": ";
  const size_t at = json.find(needle);
  if (at == std::string::npos) return "";
  const size_t start = at + needle.size();
  const size_t end = json.find_first_of(",\n", start);
  std::string value = json.substr(start, end - start);
  if (!value.empty() && value.front() == '"') value = value.substr(1, value.size() - 2);
  return value;
}

std::string summary_of(const std::string& out, const char* run) { return read_text(out + "/runs/" + run + "/summary.json"); }

std::vector<std::string> snapshots_of(const std::string& run_dir) {
  std::vector<std::string> names;
  DIR* listing = ::opendir((run_dir + "/snapshots").c_str());
  if (listing == nullptr) return names;
  while (dirent* entry = ::readdir(listing)) {
    const std::string name = entry->d_name;
    if (name.size() > 5 && name.compare(name.size() - 5, 5, ".snap") == 0) names.push_back(name);
  }
  ::closedir(listing);
  std::sort(names.begin(), names.end());
  return names;
}

CommandResult sweep(const std::string& out, const std::string& extra = "") {
  return run_maorl(std::string("sweep ") + kGrid + " " + extra + " --out " + out);
}

TEST(HarnessSweep, TinySweepWritesTheTableFromTheRunSummaries) {
  const std::string out = temp_dir("sweep_table");
  const CommandResult result = sweep(out);
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_NE(result.output.find("4/4 done"), std::string::npos) << result.output;

  const std::vector<std::string> lines = split(read_text(out + "/table.csv"), '\n');
  ASSERT_EQ(lines.size(), 3u);
  const std::string required =
      "env,agent,seeds,final_return_mean,final_return_std,success_rate,episodes_to_first_success_mean,wall_seconds_mean";
  EXPECT_EQ(lines[0].rfind(required + ",explore_success_rate,train_success_rate", 0), 0u) << lines[0];
  const std::vector<std::string> header = split(lines[0], ',');
  const char* agents[] = {"online", "offline"};
  for (int row = 0; row < 2; ++row) {
    const std::vector<std::string> cells = split(lines[(size_t)row + 1] + ",", ',');
    ASSERT_GE(cells.size(), 10u) << lines[(size_t)row + 1];
    EXPECT_EQ(cells[0], "v0");
    EXPECT_EQ(cells[1], agents[row]);  // rows follow the --agents order
    EXPECT_EQ(cells[2], "2");
    // The mean and the sample spread must be those of the two runs' own summaries.
    const std::string a = summary_of(out, kRuns[row * 2]);
    const std::string b = summary_of(out, kRuns[row * 2 + 1]);
    const double return_a = std::atof(json_field(a, "final_greedy_return").c_str());
    const double return_b = std::atof(json_field(b, "final_greedy_return").c_str());
    EXPECT_NEAR(std::atof(cells[3].c_str()), (return_a + return_b) / 2.0, 1e-5);
    EXPECT_NEAR(std::atof(cells[4].c_str()), std::fabs(return_a - return_b) / std::sqrt(2.0), 1e-5);
    const double success_mean = (std::atof(json_field(a, "greedy_success_rate_last50").c_str()) +
                                 std::atof(json_field(b, "greedy_success_rate_last50").c_str())) / 2.0;
    EXPECT_NEAR(std::atof(cells[5].c_str()), success_mean, 1e-4);
    for (int rate : {5, 8, 9}) {
      EXPECT_GE(std::atof(cells[(size_t)rate].c_str()), 0.0) << header[(size_t)rate];
      EXPECT_LE(std::atof(cells[(size_t)rate].c_str()), 1.0) << header[(size_t)rate];
    }
    // A greedy return is bounded by the goal reward and the step-limit penalties.
    EXPECT_LE(std::atof(cells[3].c_str()), 1.0);
    EXPECT_GT(std::atof(cells[3].c_str()), -20.0);
    EXPECT_GT(std::atof(cells[7].c_str()), 0.0);  // wall seconds
  }
  const std::string md = read_text(out + "/table.md");
  EXPECT_NE(md.find("| v0 | online | 2/2 |"), std::string::npos) << md;
  EXPECT_NE(md.find("| v0 | offline | 2/2 |"), std::string::npos) << md;
  EXPECT_NE(md.find("-0.174"), std::string::npos) << md;  // the report's online v0 number
  EXPECT_NE(md.find("-2.949"), std::string::npos) << md;  // the report's offline v0 number
  for (const char* run : kRuns) {
    EXPECT_TRUE(exists(out + "/runs/" + run + "/log.txt")) << run;
    EXPECT_FALSE(json_field(summary_of(out, run), "state_hash").empty()) << run;
  }
}

// Writes a run folder by hand: summary.json as cmd_run.cpp writes it and a
// two-row metrics.csv whose last row carries the given greedy distance and
// epsilon-0.05 return.
void write_fake_run(const std::string& dir, double final_return, double greedy_rate, double explore_rate, double train_rate,
                    int first_success, double wall, int distance, double explore_return) {
  ASSERT_EQ(std::system(("mkdir -p " + dir).c_str()), 0);
  FILE* f = std::fopen((dir + "/summary.json").c_str(), "wb");
  ASSERT_NE(f, nullptr);
  std::fprintf(f,
               "{\n  \"env\": \"v1\",\n  \"state_hash\": \"0x0123456789abcdef\",\n  \"final_greedy_return\": %.6f,\n"
               "  \"greedy_success_rate_last50\": %.4f,\n  \"explore_success_rate_last50\": %.4f,\n"
               "  \"train_success_rate_last50\": %.4f,\n  \"first_greedy_success_episode\": %d,\n  \"wall_seconds\": %.3f\n}\n",
               final_return, greedy_rate, explore_rate, train_rate, first_success, wall);
  std::fclose(f);
  f = std::fopen((dir + "/metrics.csv").c_str(), "wb");
  ASSERT_NE(f, nullptr);
  std::fputs("episode,greedy_return,greedy_reason,greedy_distance,explore_return,wall_seconds\n1,0,truncated,30,-8.8,0.1\n", f);
  std::fprintf(f, "2,%.6f,%s,%d,%.6f,%.3f\n", final_return, distance == 0 ? "goal" : "truncated", distance, explore_return, wall);
  std::fclose(f);
}

TEST(HarnessSweep, AggregationComputesMeanSampleSpreadAndSuccessStatistics) {
  const std::string out = temp_dir("sweep_aggregate");
  write_fake_run(out + "/runs/v1-gradalign-seed0", 1.0, 0.5, 0.25, 0.0, 10, 2.0, 0, 0.5);
  write_fake_run(out + "/runs/v1-gradalign-seed1", -2.0, 1.0, 0.75, 0.5, -1, 4.0, 6, -1.5);
  // seed 2 never ran: the cell counts two of three seeds.
  const CommandResult result = run_maorl("sweep --envs v1 --agents gradalign --seeds 0-2 --aggregate-only --out " + out);
  ASSERT_EQ(result.exit_code, 0) << result.output;
  const std::vector<std::string> lines = split(read_text(out + "/table.csv"), '\n');
  ASSERT_EQ(lines.size(), 2u);
  const std::vector<std::string> header = split(lines[0], ',');
  const std::vector<std::string> cells = split(lines[1] + ",", ',');
  ASSERT_EQ(header.size(), cells.size());
  auto cell = [&](const char* name) {
    for (size_t i = 0; i < header.size(); ++i) {
      if (header[i] == name) return cells[i];
    }
    ADD_FAILURE() << "no column " << name;
    return std::string();
  };
  EXPECT_EQ(cell("seeds"), "2");
  EXPECT_EQ(cell("seeds_expected"), "3");
  EXPECT_NEAR(std::atof(cell("final_return_mean").c_str()), -0.5, 1e-9);
  EXPECT_NEAR(std::atof(cell("final_return_std").c_str()), 3.0 / std::sqrt(2.0), 1e-6);  // sample sd, n - 1
  EXPECT_NEAR(std::atof(cell("success_rate").c_str()), 0.75, 1e-9);
  EXPECT_NEAR(std::atof(cell("explore_success_rate").c_str()), 0.5, 1e-9);
  EXPECT_NEAR(std::atof(cell("train_success_rate").c_str()), 0.25, 1e-9);
  EXPECT_NEAR(std::atof(cell("episodes_to_first_success_mean").c_str()), 10.0, 1e-9);  // only seed 0 had one
  EXPECT_EQ(cell("first_success_seeds"), "1");
  EXPECT_NEAR(std::atof(cell("wall_seconds_mean").c_str()), 3.0, 1e-9);
  EXPECT_NEAR(std::atof(cell("final_greedy_distance_mean").c_str()), 3.0, 1e-9);
  EXPECT_NEAR(std::atof(cell("final_explore_return_mean").c_str()), -0.5, 1e-9);
  EXPECT_NEAR(std::atof(cell("report_final_return_mean").c_str()), 0.42, 1e-9);
  // Last-50 scores from metrics.csv: seed 0 returns (0 + 1) / 2 with one goal
  // in two evaluations, seed 1 (0 - 2) / 2 with none; n = 2 cuts nothing, so
  // the IQM is the mean, and the bootstrap interval spans the two runs.
  EXPECT_NEAR(std::atof(cell("iqm_last50_return").c_str()), -0.25, 1e-9);
  EXPECT_NEAR(std::atof(cell("iqm_last50_return_ci_low").c_str()), -1.0, 1e-9);
  EXPECT_NEAR(std::atof(cell("iqm_last50_return_ci_high").c_str()), 0.5, 1e-9);
  EXPECT_NEAR(std::atof(cell("iqm_last50_success").c_str()), 0.25, 1e-9);
  EXPECT_NEAR(std::atof(cell("iqm_last50_success_ci_low").c_str()), 0.0, 1e-9);
  EXPECT_NEAR(std::atof(cell("iqm_last50_success_ci_high").c_str()), 0.5, 1e-9);
  const std::string md = read_text(out + "/table.md");
  EXPECT_NE(md.find("| v1 | gradalign | 2/3 | -0.500 ± 2.121 | 0.420 |"), std::string::npos) << md;
  EXPECT_NE(md.find("10.0 (1 of 2 seeds)"), std::string::npos) << md;
  EXPECT_NE(result.output.find("1 runs have no summary.json"), std::string::npos) << result.output;
}

TEST(HarnessSweep, RerunSkipsFinishedRunsAndRefusesChangedSettings) {
  const std::string out = temp_dir("sweep_rerun");
  ASSERT_EQ(sweep(out).exit_code, 0);
  std::vector<std::string> summaries, logs;
  for (const char* run : kRuns) {
    summaries.push_back(summary_of(out, run));
    logs.push_back(read_text(out + "/runs/" + run + "/log.txt"));
  }
  const std::string table = read_text(out + "/table.csv");
  const CommandResult again = sweep(out);
  ASSERT_EQ(again.exit_code, 0) << again.output;
  EXPECT_NE(again.output.find("4/4 done (4 skipped)"), std::string::npos) << again.output;
  for (size_t i = 0; i < 4; ++i) {
    EXPECT_EQ(summary_of(out, kRuns[i]), summaries[i]);
    // No process ran: a run appends its output to log.txt.
    EXPECT_EQ(read_text(out + "/runs/" + kRuns[i] + "/log.txt"), logs[i]);
  }
  EXPECT_EQ(read_text(out + "/table.csv"), table);

  // Other settings in the same folder would mix two experiments in one table.
  const CommandResult changed = run_maorl("sweep --envs v0 --agents online,offline --seeds 0-1 --episodes 3 --out " + out);
  EXPECT_EQ(changed.exit_code, 1) << changed.output;
  EXPECT_NE(changed.output.find("different configuration"), std::string::npos) << changed.output;
  EXPECT_EQ(summary_of(out, kRuns[0]), summaries[0]);
}

TEST(HarnessSweep, InterruptedRunsContinueFromTheLatestSnapshotOrRestart) {
  const std::string out = temp_dir("sweep_resume");
  ASSERT_EQ(sweep(out, "--snapshot-every 500").exit_code, 0);
  const std::string resumed_dir = out + "/runs/v0-online-seed0";
  const std::string restarted_dir = out + "/runs/v0-offline-seed1";
  const std::string resumed_hash = json_field(read_text(resumed_dir + "/summary.json"), "state_hash");
  const std::string restarted_hash = json_field(read_text(restarted_dir + "/summary.json"), "state_hash");
  ASSERT_FALSE(resumed_hash.empty());

  // Interrupted after a mid-run snapshot: no summary and no final snapshot.
  // Snapshots every 500 of its 1771 steps, of which the sweep keeps the latest two.
  std::vector<std::string> snapshots = snapshots_of(resumed_dir);
  ASSERT_EQ(snapshots.size(), 2u);
  EXPECT_EQ(snapshots[0], "step_000000001500.snap");
  ASSERT_EQ(std::remove((resumed_dir + "/summary.json").c_str()), 0);
  ASSERT_EQ(std::remove((resumed_dir + "/snapshots/" + snapshots.back()).c_str()), 0);
  const std::string continue_from = snapshots[snapshots.size() - 2];
  // Interrupted before its first snapshot.
  ASSERT_EQ(std::remove((restarted_dir + "/summary.json").c_str()), 0);
  for (const std::string& name : snapshots_of(restarted_dir)) {
    ASSERT_EQ(std::remove((restarted_dir + "/snapshots/" + name).c_str()), 0);
  }

  const CommandResult again = sweep(out, "--snapshot-every 500");
  ASSERT_EQ(again.exit_code, 0) << again.output;
  EXPECT_NE(again.output.find("(2 skipped)"), std::string::npos) << again.output;
  EXPECT_NE(again.output.find("resume v0-online-seed0 from " + continue_from), std::string::npos) << again.output;
  EXPECT_NE(again.output.find("restart v0-offline-seed1"), std::string::npos) << again.output;
  EXPECT_EQ(json_field(read_text(resumed_dir + "/summary.json"), "state_hash"), resumed_hash);
  EXPECT_EQ(json_field(read_text(restarted_dir + "/summary.json"), "state_hash"), restarted_hash);
  // The partial run is kept, not deleted.
  EXPECT_TRUE(exists(restarted_dir + ".partial-0/metrics.csv"));
  EXPECT_FALSE(exists(restarted_dir + ".partial-0/summary.json"));
}

TEST(HarnessSweep, AFailedRunIsReportedWithItsLogAndTheOthersFinish) {
  const std::string out = temp_dir("sweep_fail");
  // An interrupted run whose only snapshot is corrupt: its resume must fail.
  const std::string broken = out + "/runs/v0-online-seed0";
  ASSERT_EQ(std::system(("mkdir -p " + broken + "/snapshots").c_str()), 0);
  FILE* metrics = std::fopen((broken + "/metrics.csv").c_str(), "wb");
  ASSERT_NE(metrics, nullptr);
  std::fclose(metrics);
  FILE* snapshot = std::fopen((broken + "/snapshots/step_000000000100.snap").c_str(), "wb");
  ASSERT_NE(snapshot, nullptr);
  std::fputs("not a snapshot", snapshot);
  std::fclose(snapshot);

  const CommandResult result = sweep(out);
  EXPECT_EQ(result.exit_code, 1) << result.output;
  EXPECT_NE(result.output.find("FAILED v0-online-seed0"), std::string::npos) << result.output;
  EXPECT_NE(result.output.find(broken + "/log.txt"), std::string::npos) << result.output;
  for (int i = 1; i < 4; ++i) EXPECT_FALSE(json_field(summary_of(out, kRuns[i]), "state_hash").empty()) << kRuns[i];
  const std::vector<std::string> lines = split(read_text(out + "/table.csv"), '\n');
  ASSERT_EQ(lines.size(), 3u);
  EXPECT_EQ(lines[1].rfind("v0,online,1,", 0), 0u) << lines[1];
  EXPECT_EQ(lines[2].rfind("v0,offline,2,", 0), 0u) << lines[2];
}

TEST(HarnessSweep, BadArgumentsGiveOneErrorLineAndExitTwo) {
  const std::string out = temp_dir("sweep_bad");
  const struct {
    const char* args;
    const char* mentions;
  } cases[] = {
      {"--seeds 3-1", "3-1"},
      {"--seeds 0-2,x", "x"},
      {"--seeds 1,1", "twice"},
      {"--agents online,bogus", "bogus"},
      {"--jobs 0", "--jobs"},
      {"--set dqn.no_such_key=1", "no_such_key"},
      {"--emit pbs", "slurm"},
  };
  for (const auto& c : cases) {
    const CommandResult result = run_maorl(std::string("sweep --envs v0 --agents online ") + c.args + " --out " + out + "/x");
    EXPECT_EQ(result.exit_code, 2) << c.args << ": " << result.output;
    EXPECT_EQ(result.output.rfind("maorl: error: ", 0), 0u) << c.args << ": " << result.output;
    EXPECT_EQ(result.output.find('\n'), result.output.size() - 1) << c.args << ": " << result.output;
    EXPECT_NE(result.output.find(c.mentions), std::string::npos) << c.args << ": " << result.output;
  }
  const CommandResult no_out = run_maorl("sweep --envs v0 --agents online");
  EXPECT_EQ(no_out.exit_code, 2) << no_out.output;
  EXPECT_NE(no_out.output.find("--out"), std::string::npos) << no_out.output;
  EXPECT_FALSE(exists(out + "/x"));  // nothing was started
}

TEST(HarnessSweep, EmitSlurmWritesAJobArrayThatRunsTheSameRunFolders) {
  const std::string out = temp_dir("sweep_slurm");
  const CommandResult emitted = sweep(out, "--emit slurm");
  ASSERT_EQ(emitted.exit_code, 0) << emitted.output;
  const std::string script = read_text(out + "/sweep.sbatch");
  EXPECT_EQ(script.rfind("#!/bin/bash\n", 0), 0u);
  EXPECT_NE(script.find("\n#SBATCH --array=0-3%2\n"), std::string::npos) << script;  // --jobs 2 throttles the array
  for (const char* run : kRuns) EXPECT_NE(script.find("'" + out + "/runs/" + run + "'"), std::string::npos) << run;
  EXPECT_NE(script.find("SLURM_ARRAY_TASK_ID"), std::string::npos);
  const std::string submit = read_text(out + "/submit.sh");
  EXPECT_NE(submit.find("sbatch --parsable --dependency=afterok:$ARRAY_JOB_ID"), std::string::npos) << submit;
  EXPECT_NE(read_text(out + "/aggregate.sbatch").find("--aggregate-only"), std::string::npos);
  for (const char* file : {"sweep.sbatch", "aggregate.sbatch", "submit.sh"}) {
    EXPECT_EQ(std::system(("bash -n " + out + "/" + file).c_str()), 0) << file;
  }
  EXPECT_FALSE(exists(out + "/runs/" + kRuns[0] + "/metrics.csv"));  // emitting runs nothing

  // Without --jobs the array is not throttled; seed lists mix ranges and single seeds.
  const std::string out2 = temp_dir("sweep_slurm2");
  ASSERT_EQ(run_maorl("sweep --envs v0 --agents online --seeds 0-2,7 --out " + out2 + " --emit slurm").exit_code, 0);
  const std::string script2 = read_text(out2 + "/sweep.sbatch");
  EXPECT_NE(script2.find("\n#SBATCH --array=0-3\n"), std::string::npos) << script2;
  EXPECT_NE(script2.find("/runs/v0-online-seed7'"), std::string::npos);
  EXPECT_EQ(script2.find("/runs/v0-online-seed3'"), std::string::npos);

  // Array task 2 run by hand is the run a local sweep makes: the local sweep skips it.
  // The task's output names the run and ends with its state hash; a second call only reports it.
  ASSERT_EQ(std::system(("SLURM_ARRAY_TASK_ID=2 bash " + out + "/sweep.sbatch > " + out + "/task2.out").c_str()), 0);
  const std::string hash = json_field(summary_of(out, kRuns[2]), "state_hash");
  EXPECT_FALSE(hash.empty());
  const std::string run_dir = out + "/runs/" + kRuns[2];
  EXPECT_EQ(read_text(out + "/task2.out"),
            "maorl sweep: running " + run_dir + "\nmaorl sweep: finished " + run_dir + ", state_hash=" + hash + "\n");
  ASSERT_EQ(std::system(("SLURM_ARRAY_TASK_ID=2 bash " + out + "/sweep.sbatch > " + out + "/task2.out").c_str()), 0);
  EXPECT_EQ(read_text(out + "/task2.out"), "maorl sweep: " + run_dir + " already finished, state_hash=" + hash + "\n");
  EXPECT_NE(std::system(("SLURM_ARRAY_TASK_ID=4 bash " + out + "/sweep.sbatch 2> /dev/null").c_str()), 0);
  ASSERT_EQ(std::system(("bash " + out + "/aggregate.sbatch 2> /dev/null > /dev/null").c_str()), 0);
  EXPECT_NE(read_text(out + "/table.csv").find("\nv0,offline,1,"), std::string::npos) << read_text(out + "/table.csv");
  const CommandResult local = sweep(out);
  ASSERT_EQ(local.exit_code, 0) << local.output;
  EXPECT_NE(local.output.find("4/4 done (1 skipped)"), std::string::npos) << local.output;
}

}  // namespace
}  // namespace maorl::testing
