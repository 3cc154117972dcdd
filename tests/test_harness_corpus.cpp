// Replays the fuzz corpus (tests/corpus/<target>/) through the same entry
// points the libFuzzer targets use (tests/fuzz/*.cpp, included here without
// their libFuzzer entry), so every CI run re-checks every input the fuzzers
// ever kept, including the regression inputs of bugs they found. Each input
// must give a clean Status either way: no crash, no sanitizer report (under
// scripts/sanitize.sh), no broken fuzz invariant, and an error a user can
// read (one line that names the input).
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <dirent.h>
#include <functional>
#include <string>
#include <sys/stat.h>
#include <vector>

// Invariant failures become test failures instead of aborts.
#define MAORL_FUZZ_NO_ENTRY
#define MAORL_FUZZ_CHECK(cond, what)                            \
  do {                                                          \
    if (!(cond)) ADD_FAILURE() << "fuzz invariant violated: " << (what); \
  } while (0)
#include "tests/fuzz/fuzz_config.cpp"
#include "tests/fuzz/fuzz_dataset_csv.cpp"
#include "tests/fuzz/fuzz_layout.cpp"
#include "tests/fuzz/fuzz_minari.cpp"
#include "tests/fuzz/fuzz_snapshot.cpp"

namespace maorl {
namespace {

struct CorpusFile {
  std::string name;
  std::vector<uint8_t> bytes;
};

// Every file of tests/corpus/<target>/, in name order.
std::vector<CorpusFile> load_corpus(const char* target) {
  const std::string dir = std::string(MAORL_SOURCE_DIR) + "/tests/corpus/" + target;
  std::vector<std::string> names;
  if (DIR* d = opendir(dir.c_str())) {
    while (dirent* entry = readdir(d)) {
      if (entry->d_name[0] != '.') names.push_back(entry->d_name);
    }
    closedir(d);
  }
  std::sort(names.begin(), names.end());
  std::vector<CorpusFile> files;
  for (const std::string& name : names) {
    CorpusFile file{name, {}};
    FILE* f = std::fopen((dir + "/" + name).c_str(), "rb");
    if (f == nullptr) continue;
    uint8_t buffer[4096];
    size_t n;
    while ((n = std::fread(buffer, 1, sizeof(buffer), f)) > 0) file.bytes.insert(file.bytes.end(), buffer, buffer + n);
    std::fclose(f);
    files.push_back(std::move(file));
  }
  return files;
}

// A refusal is one line and says which input it is about.
void expect_readable_error(const Status& status, const std::string& corpus_name, const char* source) {
  if (status.is_ok()) return;
  const std::string message = status.message();
  EXPECT_FALSE(message.empty()) << corpus_name;
  EXPECT_EQ(message.find('\n'), std::string::npos) << corpus_name << ": multi-line message: " << message;
  if (source != nullptr) {
    EXPECT_NE(message.find(source), std::string::npos) << corpus_name << ": the message does not name '" << source
                                                      << "': " << message;
  }
}

struct ReplayCounts {
  int accepted = 0;
  int refused = 0;
};

ReplayCounts replay(const char* target, const std::vector<CorpusFile>& files,
                    const std::function<void(const CorpusFile&, ReplayCounts*)>& one) {
  ReplayCounts counts;
  for (const CorpusFile& file : files) {
    SCOPED_TRACE(std::string(target) + "/" + file.name);
    one(file, &counts);
  }
  std::printf("%s: %zu corpus files, %d accepted, %d refused\n", target, files.size(), counts.accepted, counts.refused);
  return counts;
}

TEST(HarnessCorpus, CorpusIsPresentAndSmall) {
  uint64_t total = 0;
  for (const char* target : {"fuzz_snapshot", "fuzz_config", "fuzz_layout", "fuzz_dataset_csv", "fuzz_minari"}) {
    const std::vector<CorpusFile> files = load_corpus(target);
    EXPECT_GE(files.size(), 2u) << target << ": the corpus is missing";
    for (const CorpusFile& file : files) total += file.bytes.size();
  }
  EXPECT_LT(total, 2u * 1024 * 1024) << "tests/corpus must stay under 2 MB";
}

TEST(HarnessCorpus, LayoutCorpusReplaysClean) {
  const std::vector<CorpusFile> files = load_corpus("fuzz_layout");
  const ReplayCounts counts = replay("fuzz_layout", files, [](const CorpusFile& file, ReplayCounts* c) {
    const Status status = fuzz::fuzz_layout_one(file.bytes.data(), file.bytes.size());
    expect_readable_error(status, file.name, fuzz::kLayoutSourceName);
    ++(status.is_ok() ? c->accepted : c->refused);
  });
  // The built-in maps are in the corpus and must be accepted.
  EXPECT_GE(counts.accepted, 2);
}

TEST(HarnessCorpus, ConfigCorpusReplaysClean) {
  const std::vector<CorpusFile> files = load_corpus("fuzz_config");
  const ReplayCounts counts = replay("fuzz_config", files, [](const CorpusFile& file, ReplayCounts* c) {
    const Status status = fuzz::fuzz_config_one(file.bytes.data(), file.bytes.size());
    expect_readable_error(status, file.name, fuzz::kConfigSourceName);
    ++(status.is_ok() ? c->accepted : c->refused);
    // Inputs that once reached __builtin_unreachable() inside toml++ 3.3.0
    // are refused before the parser sees them.
    if (file.name.rfind("regress_toml_unreachable", 0) == 0) {
      ASSERT_FALSE(status.is_ok());
      EXPECT_NE(std::string(status.message()).find("non-ASCII"), std::string::npos) << status.message();
    }
    // A string with control characters reads back from the resolved
    // configuration (the round trip inside fuzz_config_one checks it).
    // Non-ASCII text inside strings and comments stays accepted.
    if (file.name.rfind("regress_control_character_in_string", 0) == 0 || file.name.rfind("accept_", 0) == 0) {
      EXPECT_TRUE(status.is_ok()) << status.message();
    }
  });
  EXPECT_GE(counts.accepted, 1);
  EXPECT_GE(counts.refused, 1);
}

TEST(HarnessCorpus, DatasetAndRolloutCsvCorpusReplaysClean) {
  const std::vector<CorpusFile> files = load_corpus("fuzz_dataset_csv");
  const ReplayCounts counts = replay("fuzz_dataset_csv", files, [](const CorpusFile& file, ReplayCounts* c) {
    char path[64];
    const Status status = fuzz::fuzz_dataset_csv_one(file.bytes.data(), file.bytes.size(), path, sizeof(path));
    expect_readable_error(status, file.name, path);
    ++(status.is_ok() ? c->accepted : c->refused);
  });
  EXPECT_GE(counts.accepted, 1);
  EXPECT_GE(counts.refused, 1);
}

// Minari (HDF5) files: valid exports of each kind, and damaged ones
// (truncated, bytes flipped, fields removed) that must be refused in one line.
TEST(HarnessCorpus, MinariCorpusReplaysClean) {
  const std::vector<CorpusFile> files = load_corpus("fuzz_minari");
  const ReplayCounts counts = replay("fuzz_minari", files, [](const CorpusFile& file, ReplayCounts* c) {
    char path[128];
    const Status status = fuzz::fuzz_minari_one(file.bytes.data(), file.bytes.size(), path, sizeof(path));
    expect_readable_error(status, file.name, path);
    ++(status.is_ok() ? c->accepted : c->refused);
    if (file.name.rfind("accept_", 0) == 0) {
      EXPECT_TRUE(status.is_ok()) << file.name << ": " << status.message();
    }
  });
  EXPECT_GE(counts.accepted, 2);
  EXPECT_GE(counts.refused, 2);
}

TEST(HarnessCorpus, SnapshotCorpusReplaysClean) {
  const std::vector<CorpusFile> files = load_corpus("fuzz_snapshot");
  const ReplayCounts counts = replay("fuzz_snapshot", files, [](const CorpusFile& file, ReplayCounts* c) {
    const Status status = fuzz::fuzz_snapshot_one(file.bytes.data(), file.bytes.size());
    // Errors name either the image or the in-memory file it was restored from;
    // the state-section decoder names the section instead (see docs/reliability.md).
    expect_readable_error(status, file.name, nullptr);
    ++(status.is_ok() ? c->accepted : c->refused);
  });
  // The untouched snapshots (mode 0, 1 and the pristine mode-2 image) restore.
  EXPECT_GE(counts.accepted, 2);
  EXPECT_GE(counts.refused, 1);
}

}  // namespace
}  // namespace maorl
