// The JSON files of the harness go through nlohmann-json (harness/io/json_io.h):
// a run on a map whose path holds quotes, a backslash and non-ASCII letters
// writes a summary.json that JSON parsers (Debian's python3 and nlohmann)
// read back with the path intact, the sweep aggregates such a run, the
// model's halt_metrics.json parses, a corrupt summary.json is a warning
// naming the file (never a crash), and the engine core does not include
// nlohmann.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <limits>
#include <string>
#include <sys/stat.h>
#include <vector>

#include "harness/io/json_io.h"
#include "tests/harness_test_util.h"

namespace maorl::testing {
namespace {

bool exists(const std::string& path) {
  struct stat info;
  return ::stat(path.c_str(), &info) == 0;
}

void write_text(const std::string& path, const std::string& text) {
  FILE* f = std::fopen(path.c_str(), "wb");
  ASSERT_NE(f, nullptr) << path;
  std::fwrite(text.data(), 1, text.size(), f);
  std::fclose(f);
}

// Single quotes for the shell (the paths used here hold none).
std::string shell_quote(const std::string& text) { return "'" + text + "'"; }

const char* kPython = "/usr/bin/python3";

// Debian's python parses `file` and compares key `key` with the text of
// `expected_file` (both read as UTF-8, so no locale is involved).
int python_check(const std::string& file, const std::string& key, const std::string& expected_file) {
  const std::string script =
      "import json, sys\n"
      "d = json.load(open(sys.argv[1], encoding='utf-8'))\n"
      "e = open(sys.argv[3], encoding='utf-8').read()\n"
      "sys.exit(0 if d[sys.argv[2]] == e else 3)\n";
  const std::string script_path = expected_file + ".py";
  write_text(script_path, script);
  const std::string command = std::string(kPython) + " " + shell_quote(script_path) + " " + shell_quote(file) + " " +
                              key + " " + shell_quote(expected_file);
  const int status = std::system(command.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// A folder whose name holds a double quote, a backslash and a non-ASCII
// letter, with a copy of the v0 map in it.
std::string hostile_map(const std::string& root) {
  const std::string dir = root + "/q\"uo\\te-\xc3\xbc";  // q"uo\te-ü
  EXPECT_EQ(::mkdir(dir.c_str(), 0755), 0);
  const CommandResult map = run_maorl("env show --env v0");
  EXPECT_EQ(map.exit_code, 0) << map.output;
  write_text(dir + "/map.txt", map.output);
  return dir + "/map.txt";
}

TEST(HarnessJson, SummaryOfARunOnAQuotedNonAsciiMapPathParses) {
  const std::string root = temp_dir("json_path");
  const std::string map = hostile_map(root);
  const std::string run_dir = root + "/run";
  const CommandResult run =
      run_maorl("run --env " + shell_quote(map) + " --agent online --episodes 2 --out " + shell_quote(run_dir));
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const std::string summary_path = run_dir + "/summary.json";

  // nlohmann, in process.
  Json summary;
  const Status status = json_read_object_file(summary_path, &summary);
  ASSERT_TRUE(status.is_ok()) << status.message() << "\n" << read_text(summary_path);
  std::string env;
  ASSERT_TRUE(json_get_string(summary, "env", &env));
  EXPECT_EQ(env, map);
  int64_t episodes = 0;
  EXPECT_TRUE(json_get_int(summary, "episodes", &episodes));
  EXPECT_EQ(episodes, 2);
  std::string hash;
  ASSERT_TRUE(json_get_string(summary, "state_hash", &hash));
  EXPECT_NE(run.output.find("state_hash=" + hash), std::string::npos) << run.output;

  // Debian's python3, when present.
  if (exists(kPython)) {
    write_text(root + "/expected_env", map);
    EXPECT_EQ(python_check(summary_path, "env", root + "/expected_env"), 0) << read_text(summary_path);
  } else {
    std::fprintf(stderr, "note: %s missing, the python parse was not checked\n", kPython);
  }

  // The key order and the number formatting of the printf template it
  // replaced (keys one per line; a rate reads back as the %.4f value).
  const std::string text = read_text(summary_path);
  const std::vector<std::string> keys = {"env", "agent", "seed", "episodes", "steps", "state_hash", "isa",
                                         "final_greedy_return", "greedy_success_rate_last50",
                                         "explore_success_rate_last50", "train_success_rate_last50",
                                         "first_greedy_success_episode", "metrics_rows", "wall_seconds"};
  size_t at = 0;
  for (const std::string& key : keys) {
    const size_t found = text.find("\n  \"" + key + "\": ", at);
    ASSERT_NE(found, std::string::npos) << key << " in order in\n" << text;
    at = found + 1;
  }
}

// A map path that is not valid UTF-8 (a Linux file name may be any bytes):
// summary.json still parses; the bad byte is written as U+FFFD.
TEST(HarnessJson, AMapPathThatIsNotUtf8IsRefusedNamingTheKey) {
  // run.env goes into config.toml and every snapshot, which are TOML and so
  // UTF-8: a Latin-1 path would be used once and never read back (issue 16).
  const std::string root = temp_dir("json_latin1");
  const std::string dir = root + "/caf\xe9";  // Latin-1 é
  ASSERT_EQ(::mkdir(dir.c_str(), 0755), 0);
  const CommandResult map = run_maorl("env show --env v0");
  write_text(dir + "/map.txt", map.output);
  const CommandResult run = run_maorl("run --env " + shell_quote(dir + "/map.txt") + " --agent online --episodes 1 --out " +
                                      shell_quote(root + "/run"));
  EXPECT_EQ(run.exit_code, 2) << run.output;
  EXPECT_NE(run.output.find("maorl: error: run.env is not valid UTF-8"), std::string::npos) << run.output;
  struct stat info;
  EXPECT_NE(::stat((root + "/run").c_str(), &info), 0) << "nothing is created";
}

TEST(HarnessJson, SweepAggregatesARunOnAQuotedNonAsciiMapPath) {
  const std::string root = temp_dir("json_sweep");
  const std::string map = hostile_map(root);
  const std::string out = root + "/q\"sweep\\-\xc3\xbc";
  const std::string grid = "--envs " + shell_quote(map) + " --agents online --seeds 0-1 --episodes 2 --out " + shell_quote(out);
  const CommandResult sweep = run_maorl("sweep " + grid + " --jobs 1");
  ASSERT_EQ(sweep.exit_code, 0) << sweep.output;
  const std::string table = read_text(out + "/table.csv");
  EXPECT_NE(table.find("\nmap,online,2,"), std::string::npos) << table;
  const CommandResult again = run_maorl("sweep " + grid + " --aggregate-only");
  ASSERT_EQ(again.exit_code, 0) << again.output;
  EXPECT_EQ(read_text(out + "/table.csv"), table);
  EXPECT_EQ(again.output.find("warning"), std::string::npos) << again.output;
  // A rerun finds both runs finished (the state hash read by parsing).
  const CommandResult rerun = run_maorl("sweep " + grid + " --jobs 1");
  ASSERT_EQ(rerun.exit_code, 0) << rerun.output;
  EXPECT_NE(rerun.output.find("2 skipped"), std::string::npos) << rerun.output;
}

TEST(HarnessJson, CorruptSummaryIsAWarningNamingTheFile) {
  const std::string root = temp_dir("json_corrupt");
  const std::string grid = "--envs v0 --agents online --seeds 0-1 --episodes 2 --out " + root;
  ASSERT_EQ(run_maorl("sweep " + grid + " --jobs 1").exit_code, 0);
  const std::string victim = root + "/runs/v0-online-seed1/summary.json";
  const std::string original = read_text(victim);
  const std::string deep_array = std::string(100000, '[') + std::string(100000, ']');
  const std::vector<std::string> corruptions = {
      "",                                              // empty
      original.substr(0, original.size() / 2),         // truncated
      "[1, 2, 3]\n",                                   // not an object
      "{\"state_hash\": 17, \"final_greedy_return\": \"x\"}",  // wrong types
      "{\"state_hash\": \"0x1\"}",                     // fields missing
      "\xff\xfe{\"state_hash\": \"0x1\"}",             // not UTF-8
      original + "{",                                  // trailing garbage
      deep_array,                                      // deeply nested
      "{\"state_hash\": \"0x1\", \"wall_seconds\": 1e999}",  // number out of range
  };
  for (size_t i = 0; i < corruptions.size(); ++i) {
    write_text(victim, corruptions[i]);
    const CommandResult result = run_maorl("sweep " + grid + " --aggregate-only");
    EXPECT_EQ(result.exit_code, 0) << "case " << i << ": " << result.output;
    EXPECT_NE(result.output.find("warning: "), std::string::npos) << "case " << i << ": " << result.output;
    EXPECT_NE(result.output.find("runs/v0-online-seed1/summary.json"), std::string::npos)
        << "case " << i << ": " << result.output;
    EXPECT_NE(read_text(root + "/table.csv").find("\nv0,online,1,"), std::string::npos) << "case " << i;
  }
  // Running the sweep (not --aggregate-only) continues the run from its last
  // snapshot, which writes summary.json again: the table is whole again.
  write_text(victim, "{ broken");
  const CommandResult repaired = run_maorl("sweep " + grid + " --jobs 1");
  ASSERT_EQ(repaired.exit_code, 0) << repaired.output;
  EXPECT_NE(repaired.output.find("summary.json' is not valid JSON"), std::string::npos) << repaired.output;
  EXPECT_NE(read_text(root + "/table.csv").find("\nv0,online,2,"), std::string::npos);
  Json summary;
  EXPECT_TRUE(json_read_object_file(victim, &summary).is_ok()) << read_text(victim);
}

TEST(HarnessJson, HaltMetricsOfAShortFitParses) {
  const std::string root = temp_dir("json_model");
  const std::string map = hostile_map(root);
  const std::string dir = root + "/model";
  const CommandResult result =
      run_maorl("model train --env " + shell_quote(map) + " --set sngp.epochs=5 --out " + shell_quote(dir));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  Json metrics;
  const Status status = json_read_object_file(dir + "/halt_metrics.json", &metrics);
  ASSERT_TRUE(status.is_ok()) << status.message();
  std::string env;
  EXPECT_TRUE(json_get_string(metrics, "env", &env));
  EXPECT_EQ(env, map);
  double recall = -1.0;
  EXPECT_TRUE(json_get_number(metrics, "halt_recall", &recall));
  EXPECT_GE(recall, 0.0);
  EXPECT_LE(recall, 1.0);
  const auto sngp = metrics.find("sngp");
  ASSERT_NE(sngp, metrics.end());
  int64_t epochs = 0;
  EXPECT_TRUE(json_get_int(*sngp, "epochs", &epochs));
  EXPECT_EQ(epochs, 5);
  const auto thresholds = metrics.find("thresholds");
  ASSERT_NE(thresholds, metrics.end());
  ASSERT_TRUE(thresholds->is_array());
  EXPECT_EQ(thresholds->size(), 16u);
  if (exists(kPython)) {
    write_text(root + "/expected_env", map);
    EXPECT_EQ(python_check(dir + "/halt_metrics.json", "env", root + "/expected_env"), 0);
  }
  // The maps as PNG beside their SVGs, when the converter is installed.
  if (std::system("command -v rsvg-convert >/dev/null 2>&1") == 0) {
    for (const char* png : {"/halt_map.png", "/variance_map.png"}) {
      EXPECT_EQ(read_text(dir + png).substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8)) << png;
    }
    EXPECT_NE(result.output.find("halt_map.png, variance_map.png"), std::string::npos) << result.output;
  }
}

TEST(HarnessJson, NumbersKeepTheirPrintfPrecision) {
  EXPECT_EQ(json_fixed(1.0 / 3.0, 4), 0.3333);
  EXPECT_EQ(json_fixed(-8.82, 6), -8.82);
  EXPECT_EQ(json_general(0.000123456789, 6), 0.000123457);
  Json doc = Json::object();
  doc["rate"] = json_fixed(1.0 / 30.0, 4);
  doc["inf"] = std::numeric_limits<double>::infinity();
  doc["bad"] = std::string("a\xff" "b");
  const std::string text = json_text(doc);
  EXPECT_EQ(text, "{\n  \"rate\": 0.0333,\n  \"inf\": null,\n  \"bad\": \"a\xef\xbf\xbd" "b\"\n}\n");
  Json back;
  std::string problem;
  ASSERT_TRUE(json_parse_object(text, &back, &problem)) << problem;
  double rate = 0.0;
  ASSERT_TRUE(json_get_number(back, "rate", &rate));
  EXPECT_EQ(rate, std::strtod("0.0333", nullptr));
  EXPECT_FALSE(json_get_number(back, "inf", &rate));
  EXPECT_FALSE(json_get_number(back, "bad", &rate));
  EXPECT_FALSE(json_get_number(back, "missing", &rate));
}

// grep -rl exits 0 when it lists a file, 1 when it searched everything and
// found nothing, 2 on an error (a folder missing, a file unreadable). Only
// exit 1 with no output means "no mention"; an empty output from a grep that
// failed proves nothing, so that fails the test.
struct GrepResult {
  int exit_code;
  std::string files;
};

GrepResult grep_files_mentioning(const std::string& word, const std::vector<std::string>& folders) {
  std::string command = "grep -rl ";
  command.append(word);
  for (const std::string& folder : folders) command.append(" ").append(MAORL_SOURCE_DIR).append("/").append(folder);
  GrepResult result{-1, ""};
  FILE* pipe = popen(command.c_str(), "r");
  if (pipe == nullptr) return result;
  char buffer[4096];
  size_t n;
  while ((n = std::fread(buffer, 1, sizeof(buffer), pipe)) > 0) result.files.append(buffer, n);
  const int status = pclose(pipe);
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return result;
}

TEST(HarnessJson, EngineCoreDoesNotIncludeNlohmann) {
  // The same search over the JSON layer must find it, or the tool is not
  // searching what this test thinks it does.
  const GrepResult control = grep_files_mentioning("nlohmann", {"harness/io"});
  ASSERT_EQ(control.exit_code, 0) << "grep over harness/io failed: " << control.files;
  ASSERT_NE(control.files.find("json_io"), std::string::npos) << control.files;
  const GrepResult core = grep_files_mentioning("nlohmann", {"core", "alloc", "env", "models", "align"});
  EXPECT_EQ(core.exit_code, 1) << "grep exits 0 when it finds a file, 2 when it cannot search";
  EXPECT_EQ(core.files, "") << "files of the engine core that mention nlohmann";
}

}  // namespace
}  // namespace maorl::testing
