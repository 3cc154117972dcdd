// maorl sweep --variants: each variant is the plain sweep `--out OUT/<variant>`
// with the variant's settings appended to --set, so its folders, tables and
// resumption are exactly that sweep's; the top-level tables gather them.
#include <gtest/gtest.h>

#include <cstdio>
#include <string>
#include <sys/stat.h>
#include <vector>

#include "tests/harness_test_util.h"

namespace maorl::testing {
namespace {

const char* kGrid = "--envs v1 --agents online,offline --seeds 0-1 --episodes 2 --jobs 2";
const char* kVariants[] = {"default", "lr_small"};
const char* kRunNames[] = {"v1-online-seed0", "v1-online-seed1", "v1-offline-seed0", "v1-offline-seed1"};

bool exists(const std::string& path) {
  struct stat info;
  return ::stat(path.c_str(), &info) == 0;
}

std::vector<std::string> lines_of(const std::string& text) {
  std::vector<std::string> lines;
  size_t start = 0;
  while (start < text.size()) {
    size_t end = text.find('\n', start);
    if (end == std::string::npos) end = text.size();
    lines.push_back(text.substr(start, end - start));
    start = end + 1;
  }
  return lines;
}

std::string write_file(const std::string& path, const std::string& text) {
  FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) return "";
  std::fputs(text.c_str(), f);
  std::fclose(f);
  return path;
}

TEST(HarnessSweepVariants, EachVariantIsThePlainSubSweepAndTheTopTableGathersThem) {
  const std::string out = temp_dir("sweep_variants");
  const std::string file = write_file(out + "/variants.toml",
                                      "# the learning-rate ablation\n[variant.default]\n\n[variant.lr_small]\n\"dqn.lr\" = 0.0001\n");
  const std::string variants_sweep = std::string("sweep ") + kGrid + " --variants " + file + " --out " + out + "/grid";
  const std::string plain_lr_small = std::string("sweep ") + kGrid + " --set dqn.lr=0.0001 --out " + out + "/grid/lr_small";

  // A sub-sweep run by hand first: the variants sweep must pick its runs up.
  const CommandResult plain = run_maorl(plain_lr_small);
  ASSERT_EQ(plain.exit_code, 0) << plain.output;
  const CommandResult first = run_maorl(variants_sweep);
  ASSERT_EQ(first.exit_code, 0) << first.output;
  EXPECT_NE(first.output.find("8/8 done (4 skipped)"), std::string::npos) << first.output;

  std::vector<std::string> logs;
  for (const char* variant : kVariants) {
    const std::string dir = out + "/grid/" + variant;
    for (const char* run : kRunNames) {
      const std::string summary = read_text(dir + "/runs/" + run + "/summary.json");
      EXPECT_NE(summary.find("\"state_hash\": \"0x"), std::string::npos) << variant << "/" << run;
      logs.push_back(read_text(dir + "/runs/" + run + "/log.txt"));
    }
    for (const char* table : {"table.csv", "table.md", "improvement.csv"}) EXPECT_TRUE(exists(dir + "/" + table)) << dir << table;
  }
  // The variant's setting reached its runs' configuration, and only theirs.
  const std::string default_config = read_text(out + "/grid/default/runs/v1-online-seed0/config.toml");
  const std::string small_config = read_text(out + "/grid/lr_small/runs/v1-online-seed0/config.toml");
  EXPECT_NE(default_config, small_config);
  EXPECT_NE(small_config.find("lr = 0.0001"), std::string::npos) << small_config;

  // Top-level table: each variant's rows are its own table's rows with the
  // variant in front, in the file's order.
  const std::vector<std::string> top = lines_of(read_text(out + "/grid/table.csv"));
  ASSERT_EQ(top.size(), 5u);
  size_t row = 1;
  for (const char* variant : kVariants) {
    const std::vector<std::string> own = lines_of(read_text(out + "/grid/" + variant + "/table.csv"));
    ASSERT_EQ(own.size(), 3u) << variant;
    EXPECT_EQ(top[0], "variant," + own[0]);
    EXPECT_NE(own[0].find("iqm_last50_success_ci_high"), std::string::npos) << own[0];
    for (size_t i = 1; i < own.size(); ++i, ++row) EXPECT_EQ(top[row], std::string(variant) + "," + own[i]);
  }
  // Every ordered pair of the 4 (agent, variant) entries, for both scores.
  const std::vector<std::string> improvement = lines_of(read_text(out + "/grid/improvement.csv"));
  ASSERT_EQ(improvement.size(), 1u + 12u * 2u);
  EXPECT_EQ(improvement[0], "env,variant_x,agent_x,variant_y,agent_y,p_improve,ci_low,ci_high,score,seeds_x,seeds_y");
  EXPECT_EQ(improvement[1].rfind("v1,default,online,default,offline,", 0), 0u) << improvement[1];
  const std::string md = read_text(out + "/grid/table.md");
  EXPECT_NE(md.find("| lr_small | v1 | offline | 2/2 |"), std::string::npos) << md;
  EXPECT_NE(md.find("--variants " + file), std::string::npos) << md;

  // Resuming the same command reruns nothing (a run appends to its log.txt).
  const std::string top_table = read_text(out + "/grid/table.csv");
  const std::string small_table = read_text(out + "/grid/lr_small/table.csv");
  const CommandResult again = run_maorl(variants_sweep);
  ASSERT_EQ(again.exit_code, 0) << again.output;
  EXPECT_NE(again.output.find("8/8 done (8 skipped)"), std::string::npos) << again.output;
  size_t index = 0;
  for (const char* variant : kVariants) {
    for (const char* run : kRunNames) {
      EXPECT_EQ(read_text(out + "/grid/" + variant + "/runs/" + run + "/log.txt"), logs[index++]) << variant << "/" << run;
    }
  }
  EXPECT_EQ(read_text(out + "/grid/table.csv"), top_table);
  // The variant's folder is the plain sub-sweep's, table and all.
  const CommandResult plain_again = run_maorl(plain_lr_small);
  ASSERT_EQ(plain_again.exit_code, 0) << plain_again.output;
  EXPECT_NE(plain_again.output.find("4/4 done (4 skipped)"), std::string::npos) << plain_again.output;
  EXPECT_EQ(read_text(out + "/grid/lr_small/table.csv"), small_table);
  // --aggregate-only works with --variants and writes the same tables.
  const CommandResult aggregate = run_maorl(variants_sweep + " --aggregate-only");
  ASSERT_EQ(aggregate.exit_code, 0) << aggregate.output;
  EXPECT_EQ(read_text(out + "/grid/table.csv"), top_table);
}

TEST(HarnessSweepVariants, BadVariantFilesGiveOneErrorLineAndStartNothing) {
  const std::string out = temp_dir("sweep_variants_bad");
  const struct {
    const char* file;
    const char* extra;
    const char* mentions;
  } cases[] = {
      {"[variant.\"a/b\"]\n", "", "a/b"},
      {"[variant.\"..\"]\n", "", "'..'"},
      {"[variant.x]\n\"dqn.no_such_key\" = 1\n", "", "no_such_key"},
      {"[variant.x]\n\"dqn.lr\" = 5.0\n", "", "out of range"},
      {"[variant.x]\n\"dqn.batch_size\" = 2.5\n", "", "integer"},
      {"[variant.x]\n\"dqn.lr\" = [1]\n", "", "must be a number"},
      {"[sweep]\n", "", "[variant.NAME]"},
      {"# nothing\n", "", "defines no variant"},
      {"[variant.x\n", "", "invalid TOML"},
      {"[variant.x]\n", "--emit slurm", "--emit slurm"},
  };
  int n = 0;
  for (const auto& c : cases) {
    const std::string file = write_file(out + "/v" + std::to_string(n++) + ".toml", c.file);
    const CommandResult result =
        run_maorl("sweep --envs v1 --agents online --seeds 0 --episodes 2 --variants " + file + " " + c.extra + " --out " + out + "/x");
    EXPECT_EQ(result.exit_code, 2) << c.file << ": " << result.output;
    EXPECT_EQ(result.output.rfind("maorl: error: ", 0), 0u) << c.file << ": " << result.output;
    EXPECT_EQ(result.output.find('\n'), result.output.size() - 1) << c.file << ": " << result.output;
    EXPECT_NE(result.output.find(c.mentions), std::string::npos) << c.file << ": " << result.output;
  }
  const CommandResult missing = run_maorl("sweep --envs v1 --agents online --variants " + out + "/none.toml --out " + out + "/x");
  EXPECT_EQ(missing.exit_code, 2) << missing.output;
  EXPECT_NE(missing.output.find("cannot read"), std::string::npos) << missing.output;
  EXPECT_FALSE(exists(out + "/x"));  // nothing was started
}

}  // namespace
}  // namespace maorl::testing
