// maorl figures: a PNG beside every SVG (--format svg,png by default, svg or
// png alone on request), PNGs that are PNGs of the SVG's size (signature and
// IHDR chunk), reproducible SVGs (and PNGs) on a second run, and a missing
// rsvg-convert reported in one line with the SVGs still written.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <dirent.h>
#include <sys/stat.h>
#include <string>
#include <vector>

#include "tests/harness_test_util.h"

namespace maorl::testing {
namespace {

std::vector<std::string> files_ending(const std::string& dir, const std::string& suffix) {
  std::vector<std::string> names;
  DIR* listing = ::opendir(dir.c_str());
  if (listing == nullptr) return names;
  while (dirent* entry = ::readdir(listing)) {
    const std::string name = entry->d_name;
    if (name.size() > suffix.size() && name.compare(name.size() - suffix.size(), suffix.size(), suffix) == 0) {
      names.push_back(name);
    }
  }
  ::closedir(listing);
  return names;
}

bool is_directory(const std::string& path) {
  struct stat info;
  return ::stat(path.c_str(), &info) == 0 && S_ISDIR(info.st_mode);
}

std::string stem(const std::string& name) { return name.substr(0, name.size() - 4); }

// The width and height attributes of the <svg> element.
bool svg_size(const std::string& svg, int* width, int* height) {
  const size_t tag = svg.find("<svg");
  if (tag == std::string::npos) return false;
  const size_t w = svg.find(" width=\"", tag);
  const size_t h = svg.find(" height=\"", tag);
  if (w == std::string::npos || h == std::string::npos) return false;
  *width = (int)std::lround(std::strtod(svg.c_str() + w + 8, nullptr));
  *height = (int)std::lround(std::strtod(svg.c_str() + h + 9, nullptr));
  return true;
}

uint32_t big_endian(const std::string& bytes, size_t at) {
  return (uint32_t)(uint8_t)bytes[at] << 24 | (uint32_t)(uint8_t)bytes[at + 1] << 16 |
         (uint32_t)(uint8_t)bytes[at + 2] << 8 | (uint32_t)(uint8_t)bytes[at + 3];
}

// Checks the PNG signature and that the first chunk is IHDR with the SVG's size.
void expect_png_of_svg_size(const std::string& png_path, const std::string& svg_path) {
  const std::string png = read_text(png_path);
  ASSERT_GE(png.size(), 33u) << png_path;
  EXPECT_EQ(png.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8)) << png_path;
  EXPECT_EQ(big_endian(png, 8), 13u) << png_path << ": IHDR length";
  EXPECT_EQ(png.substr(12, 4), "IHDR") << png_path;
  int width = 0, height = 0;
  ASSERT_TRUE(svg_size(read_text(svg_path), &width, &height)) << svg_path;
  EXPECT_EQ(big_endian(png, 16), (uint32_t)width) << png_path;
  EXPECT_EQ(big_endian(png, 20), (uint32_t)height) << png_path;
}

bool have_converter() { return std::system("command -v rsvg-convert >/dev/null 2>&1") == 0; }

class Figures : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    run_dir_ = new std::string(temp_dir("figures") + "/run");
    const CommandResult run = run_maorl("run --env v0 --agent online --episodes 3 --out " + *run_dir_);
    ASSERT_EQ(run.exit_code, 0) << run.output;
  }
  static void TearDownTestSuite() {
    delete run_dir_;
    run_dir_ = nullptr;
  }
  // A fresh copy of the run folder (without figures).
  static std::string copy_of_run(const char* tag) {
    const std::string dir = temp_dir(tag) + "/run";
    EXPECT_EQ(std::system(("cp -r " + *run_dir_ + " " + dir).c_str()), 0);
    return dir;
  }
  static std::string* run_dir_;
};
std::string* Figures::run_dir_ = nullptr;

TEST_F(Figures, DefaultWritesAPngOfTheSameSizeBesideEverySvgReproducibly) {
  if (!have_converter()) GTEST_SKIP() << "rsvg-convert is not installed (apt-get install librsvg2-bin)";
  const std::string dir = copy_of_run("figures_default");
  const CommandResult first = run_maorl("figures " + dir);
  ASSERT_EQ(first.exit_code, 0) << first.output;
  const std::string figures = dir + "/figures";
  const std::vector<std::string> svgs = files_ending(figures, ".svg");
  ASSERT_GE(svgs.size(), 3u) << first.output;
  EXPECT_NE(first.output.find("figures=" + std::to_string(svgs.size()) + "\npng=" + std::to_string(svgs.size())),
            std::string::npos)
      << first.output;
  EXPECT_EQ(files_ending(figures, ".png").size(), svgs.size());
  EXPECT_TRUE(files_ending(figures, ".tmp").empty());
  std::vector<std::string> svg_bytes, png_bytes;
  for (const std::string& svg : svgs) {
    expect_png_of_svg_size(figures + "/" + stem(svg) + ".png", figures + "/" + svg);
    svg_bytes.push_back(read_text(figures + "/" + svg));
    png_bytes.push_back(read_text(figures + "/" + stem(svg) + ".png"));
  }
  const CommandResult second = run_maorl("figures " + dir + " --format svg,png");
  ASSERT_EQ(second.exit_code, 0) << second.output;
  for (size_t i = 0; i < svgs.size(); ++i) {
    EXPECT_EQ(read_text(figures + "/" + svgs[i]), svg_bytes[i]) << svgs[i] << " differs on the second run";
    // rsvg-convert (cairo) writes no time chunk: the PNG is reproducible too.
    EXPECT_EQ(read_text(figures + "/" + stem(svgs[i]) + ".png"), png_bytes[i]) << stem(svgs[i]) << ".png differs";
  }
}

TEST_F(Figures, FormatSvgOrPngAlone) {
  if (!have_converter()) GTEST_SKIP() << "rsvg-convert is not installed (apt-get install librsvg2-bin)";
  const std::string svg_only = copy_of_run("figures_svg");
  const CommandResult svg = run_maorl("figures " + svg_only + " --format svg");
  ASSERT_EQ(svg.exit_code, 0) << svg.output;
  EXPECT_GE(files_ending(svg_only + "/figures", ".svg").size(), 3u);
  EXPECT_TRUE(files_ending(svg_only + "/figures", ".png").empty());

  const std::string png_only = copy_of_run("figures_png");
  const CommandResult png = run_maorl("figures --format=png " + png_only);
  ASSERT_EQ(png.exit_code, 0) << png.output;
  EXPECT_TRUE(files_ending(png_only + "/figures", ".svg").empty());
  EXPECT_EQ(files_ending(png_only + "/figures", ".png").size(), files_ending(svg_only + "/figures", ".svg").size());
  for (const std::string& name : files_ending(png_only + "/figures", ".png")) {
    expect_png_of_svg_size(png_only + "/figures/" + name, svg_only + "/figures/" + stem(name) + ".svg");
  }

  const CommandResult bad = run_maorl("figures " + png_only + " --format jpeg");
  EXPECT_EQ(bad.exit_code, 2) << bad.output;
  EXPECT_NE(bad.output.find("--format takes svg, png or svg,png"), std::string::npos) << bad.output;
}

// PATH without rsvg-convert: the SVGs are written and one line says why
// there is no PNG; an explicit request for PNG makes that an error (exit 1).
TEST_F(Figures, MissingConverterIsOneLineAndTheSvgsAreStillWritten) {
  struct Case {
    const char* format;
    int exit_code;
    const char* level;
  };
  for (const Case& c : {Case{"", 0, "note"}, Case{" --format svg,png", 1, "error"}, Case{" --format png", 1, "error"}}) {
    const std::string nopath = copy_of_run("figures_nopath");
    const std::string command = std::string("env PATH=/nonexistent ") + MAORL_BINARY_DIR + "/harness/maorl figures " + nopath +
                                c.format + " 2>&1";
    FILE* pipe = popen(command.c_str(), "r");
    ASSERT_NE(pipe, nullptr);
    std::string output;
    char buffer[4096];
    size_t n;
    while ((n = std::fread(buffer, 1, sizeof(buffer), pipe)) > 0) output.append(buffer, n);
    const int status = pclose(pipe);
    EXPECT_EQ(WIFEXITED(status) ? WEXITSTATUS(status) : -1, c.exit_code) << c.format << ": " << output;
    const std::string line = std::string("maorl figures: ") + c.level + ": rsvg-convert not found on PATH";
    EXPECT_NE(output.find(line), std::string::npos) << output;
    EXPECT_EQ(output.find("rsvg-convert not found"), output.rfind("rsvg-convert not found")) << "said once: " << output;
    EXPECT_GE(files_ending(nopath + "/figures", ".svg").size(), 3u) << c.format;
    EXPECT_TRUE(files_ending(nopath + "/figures", ".png").empty()) << c.format;
  }
}

// Figures named after the report's, a policy map of the final network with
// the layout marked, --out elsewhere than the run folder, and one clear
// line for each bad option.
TEST_F(Figures, ReportNamesPolicyMapOutFolderAndBadOptions) {
  const std::string dir = copy_of_run("figures_names");
  const std::string out = temp_dir("figures_out") + "/figs";
  const CommandResult result = run_maorl("figures " + dir + " --out " + out + " --format svg --smooth 2 --band iqr");
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_FALSE(is_directory(dir + "/figures")) << "--out writes nothing into the run folder";
  for (const char* name : {"fig6_1_rollout_return_v0.svg", "fig6_3_final_distance_v0.svg", "return_explore_v0.svg",
                           "policy_v0_online_seed0.svg", "profile_success_v0.svg", "profile_return_v0.svg",
                           "interval_iqm_v0.svg", "interval_iqm_v0.csv"}) {
    EXPECT_FALSE(read_text(out + "/" + name).empty()) << name << "\n" << result.output;
  }
  const std::string chart = read_text(out + "/fig6_1_rollout_return_v0.svg");
  EXPECT_NE(chart.find("trailing mean of 2 episodes"), std::string::npos);
  EXPECT_NE(chart.find("inter-quartile range"), std::string::npos);
  EXPECT_NE(chart.find(">training episode</text>"), std::string::npos);
  // One finished run: its profile falls from 1 to 0 at its score, and the
  // interval plot has one row whose interval is the score itself.
  const std::string interval = read_text(out + "/interval_iqm_v0.csv");
  EXPECT_EQ(interval.rfind("env,agent,score,runs,iqm,ci_low,ci_high\nv0,online,success,1,", 0), 0u) << interval;
  EXPECT_NE(read_text(out + "/profile_return_v0.svg").find(">online (1 run)</text>"), std::string::npos);
  const std::string policy = read_text(out + "/policy_v0_online_seed0.svg");
  EXPECT_NE(policy.find("class=\"goal\""), std::string::npos);
  EXPECT_NE(policy.find("class=\"start\""), std::string::npos);
  EXPECT_NE(policy.find(">greedy value max_a Q(s, a), mean over the 4 headings</text>"), std::string::npos);
  EXPECT_NE(policy.find(" reach the goal, "), std::string::npos);

  // A damaged summary.json leaves the run out of the scores, as the sweep's
  // table does, with one warning; the curves are still drawn.
  const std::string damaged = copy_of_run("figures_damaged");
  FILE* truncated = std::fopen((damaged + "/summary.json").c_str(), "wb");
  ASSERT_NE(truncated, nullptr);
  std::fputs("{\"state_hash\": ", truncated);
  std::fclose(truncated);
  const std::string damaged_out = temp_dir("figures_damaged_out") + "/figs";
  const CommandResult partial = run_maorl("figures " + damaged + " --out " + damaged_out + " --format svg");
  EXPECT_EQ(partial.exit_code, 0) << partial.output;
  EXPECT_NE(partial.output.find("maorl figures: warning: "), std::string::npos) << partial.output;
  EXPECT_NE(partial.output.find("run left out of the profiles and interval plots"), std::string::npos) << partial.output;
  EXPECT_FALSE(read_text(damaged_out + "/fig6_1_rollout_return_v0.svg").empty());
  EXPECT_TRUE(read_text(damaged_out + "/interval_iqm_v0.svg").empty()) << "no finished run, no interval plot";

  struct Bad {
    std::string args;
    int exit_code;
    const char* message;
  };
  const Bad cases[] = {
      {"figures " + dir + " --smooth 0", 2, "--smooth takes a window of 1 or more episodes"},
      {"figures " + dir + " --smooth ten", 2, "--smooth takes a window of 1 or more episodes"},
      {"figures " + dir + " --band sd", 2, "--band takes ci"},
      {"figures " + dir + " --heatmap-episodes 5,x", 2, "--heatmap-episodes takes episode numbers"},
      {"figures " + dir + " " + dir, 2, "need --out OUT"},
      {"figures " + dir + " " + dir + " --out " + out, 1, "is in both"},
      {"figures " + dir + "/nonexistent", 1, "is not a folder"},
  };
  for (const Bad& c : cases) {
    const CommandResult bad = run_maorl(c.args);
    EXPECT_EQ(bad.exit_code, c.exit_code) << c.args << ": " << bad.output;
    EXPECT_EQ(bad.output.rfind("maorl: error: ", 0), 0u) << c.args << ": " << bad.output;
    EXPECT_NE(bad.output.find(c.message), std::string::npos) << c.args << ": " << bad.output;
    EXPECT_EQ(std::count(bad.output.begin(), bad.output.end(), '\n'), 1) << "one line: " << bad.output;
  }
}

}  // namespace
}  // namespace maorl::testing
