#include <gtest/gtest.h>

#include <cstdio>
#include <string>
#include <sys/stat.h>
#include <unistd.h>
#include <vector>

#include "core/snapshot.h"

namespace maorl {
namespace {

struct ToyConfig {
  int64_t weights = 5;
};
#define MAORL_TOY_STATE(X)           \
  X(float, weights, cfg.weights)     \
  X(int64_t, step, 1)                \
  X(uint64_t, rng, 4)
MAORL_DECLARE_STATE(ToyState, ToyConfig, MAORL_TOY_STATE)

struct Fixture {
  Arena arena;
  ToyConfig cfg;
  ToyState state;
  Fixture() {
    MAORL_ASSERT(arena.init("toy", 4096).is_ok());
    MAORL_ASSERT(state.allocate(arena, cfg).is_ok());
  }
};

std::string temp_dir() {
  char pattern[] = "/tmp/maorl_snapshot_test_XXXXXX";
  const char* dir = mkdtemp(pattern);
  MAORL_ASSERT(dir != nullptr);
  return dir;
}

std::vector<unsigned char> read_file(const std::string& path) {
  std::vector<unsigned char> bytes;
  FILE* f = std::fopen(path.c_str(), "rb");
  MAORL_ASSERT(f != nullptr);
  int c;
  while ((c = std::fgetc(f)) != EOF) bytes.push_back((unsigned char)c);
  std::fclose(f);
  return bytes;
}

Status write_toy(const std::string& path, const ToyState& state, uint64_t config_hash) {
  SnapshotWriter writer;
  MAORL_TRY(writer.open(path.c_str(), 2, config_hash, 17, 0xabcdef));
  MAORL_TRY(write_state_section(writer, state));
  MAORL_TRY(writer.begin_section("notes", 5));
  MAORL_TRY(writer.write("hello", 5));
  MAORL_TRY(writer.end_section());
  return writer.commit();
}

TEST(Snapshot, RoundTripIsBitExact) {
  Fixture a;
  for (int i = 0; i < 5; ++i) a.state.weights[i] = 0.1f * (float)i - 0.3f;
  a.state.step[0] = 123456789;
  for (int i = 0; i < 4; ++i) a.state.rng[i] = 0x0123456789abcdefULL * (uint64_t)(i + 1);
  const std::string path = temp_dir() + "/toy.snap";
  ASSERT_TRUE(write_toy(path, a.state, 42).is_ok());

  SnapshotReader reader;
  ASSERT_TRUE(reader.open(path.c_str()).is_ok());
  EXPECT_EQ(reader.config_hash(), 42u);
  EXPECT_EQ(reader.step(), 17u);
  EXPECT_EQ(reader.state_hash(), 0xabcdefu);
  Fixture b;
  Status status = read_state_section(reader, b.state);
  ASSERT_TRUE(status.is_ok()) << status.message();
  EXPECT_EQ(std::memcmp(a.state.weights, b.state.weights, 5 * sizeof(float)), 0);
  EXPECT_EQ(b.state.step[0], 123456789);
  Hasher ha, hb;
  hash_state(ha, a.state);
  hash_state(hb, b.state);
  EXPECT_EQ(ha.digest(), hb.digest());
}

TEST(Snapshot, HashChangesWithAnyField) {
  Fixture a;
  Hasher h0;
  hash_state(h0, a.state);
  a.state.rng[3] ^= 1;
  Hasher h1;
  hash_state(h1, a.state);
  EXPECT_NE(h0.digest(), h1.digest());
}

TEST(Snapshot, RefusesEveryTruncationAndEveryByteFlip) {
  Fixture a;
  for (int i = 0; i < 5; ++i) a.state.weights[i] = (float)i;
  const std::string dir = temp_dir();
  const std::string path = dir + "/toy.snap";
  ASSERT_TRUE(write_toy(path, a.state, 7).is_ok());
  const std::vector<unsigned char> good = read_file(path);
  ASSERT_GT(good.size(), 100u);

  for (size_t length = 0; length < good.size(); ++length) {
    SnapshotReader reader;
    Status status = reader.open_bytes(good.data(), length, "truncated");
    EXPECT_FALSE(status.is_ok()) << "accepted a snapshot truncated to " << length << " bytes";
  }
  for (size_t i = 0; i < good.size(); ++i) {
    std::vector<unsigned char> bad = good;
    bad[i] ^= 0x5a;
    SnapshotReader reader;
    Status status = reader.open_bytes(bad.data(), bad.size(), "flipped");
    if (status.is_ok()) {
      // The only bytes not under a checksum are ones whose change the reader
      // must still catch when restoring: none may pass the container check.
      ADD_FAILURE() << "accepted a snapshot with byte " << i << " flipped";
    }
  }
}

TEST(Snapshot, RefusesForeignAndWrongVersionFiles) {
  SnapshotReader reader;
  const char text[] = "this is a text file, not a snapshot, and it is long enough to pass the size check...";
  Status status = reader.open_bytes((const unsigned char*)text, sizeof(text), "text");
  EXPECT_FALSE(status.is_ok());
  EXPECT_NE(std::string(status.message()).find("not a maorl snapshot"), std::string::npos);

  Fixture a;
  const std::string path = temp_dir() + "/toy.snap";
  ASSERT_TRUE(write_toy(path, a.state, 7).is_ok());
  std::vector<unsigned char> bytes = read_file(path);
  const uint32_t other_version = kSnapshotFormatVersion + 1;
  std::memcpy(bytes.data() + 8, &other_version, 4);
  const uint64_t checksum = hash_bytes(bytes.data(), 40);
  std::memcpy(bytes.data() + 40, &checksum, 8);
  status = reader.open_bytes(bytes.data(), bytes.size(), "future");
  EXPECT_FALSE(status.is_ok());
  EXPECT_NE(std::string(status.message()).find("format version"), std::string::npos);
}

TEST(Snapshot, RefusesStateOfAnotherConfiguration) {
  Fixture a;
  const std::string path = temp_dir() + "/toy.snap";
  ASSERT_TRUE(write_toy(path, a.state, 7).is_ok());
  SnapshotReader reader;
  ASSERT_TRUE(reader.open(path.c_str()).is_ok());
  Arena arena;
  ASSERT_TRUE(arena.init("other", 4096).is_ok());
  ToyConfig other;
  other.weights = 6;
  ToyState state;
  ASSERT_TRUE(state.allocate(arena, other).is_ok());
  Status status = read_state_section(reader, state);
  EXPECT_FALSE(status.is_ok());
  EXPECT_NE(std::string(status.message()).find("different configuration"), std::string::npos) << status.message();
}

TEST(Snapshot, FailedWriteKeepsPreviousFile) {
  Fixture a;
  a.state.step[0] = 1;
  const std::string path = temp_dir() + "/toy.snap";
  ASSERT_TRUE(write_toy(path, a.state, 7).is_ok());
  const std::vector<unsigned char> before = read_file(path);
  {
    SnapshotWriter writer;
    ASSERT_TRUE(writer.open(path.c_str(), 1, 7, 18, 0).is_ok());
    ASSERT_TRUE(writer.begin_section("partial", 4).is_ok());
    ASSERT_TRUE(writer.write("ab", 2).is_ok());
    // The writer goes out of scope without commit, as on a crash or error.
  }
  EXPECT_EQ(read_file(path), before);
  struct stat info;
  EXPECT_NE(stat((path + ".tmp").c_str(), &info), 0) << "temporary file left behind";
}

TEST(Snapshot, WriterReportsUnwritableDirectory) {
  SnapshotWriter writer;
  Status status = writer.open("/nonexistent-dir/x.snap", 1, 0, 0, 0);
  EXPECT_FALSE(status.is_ok());
  EXPECT_NE(std::string(status.message()).find("cannot create"), std::string::npos);
}

}  // namespace
}  // namespace maorl
