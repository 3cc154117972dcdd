// The one list of state tables (docs/decisions.md D48): every agent's list
// covers exactly the state tables its arenas hold, every listed table is in
// the state hash and in the snapshot, and each arena holds exactly what the
// memory plan said.
#include <gtest/gtest.h>

#include <cstdlib>
#include <cstring>
#include <type_traits>
#include <string>

#include "harness/engine/engine.h"
#include "harness_test_util.h"

namespace maorl {
namespace {

using testing::make_config;
using testing::make_engine;

RunConfig small_config(const char* agent) {
  RunConfig config = make_config("v0", agent, 3, 2);
  config.sngp.epochs = 2;
  return config;
}

class TablesPerAgent : public ::testing::TestWithParam<const char*> {};

TEST_P(TablesPerAgent, ListCoversEveryAllocatedStateTable) {
  auto engine = make_engine(small_config(GetParam()));
  StateTableList list;
  engine_tables(*engine, &list);
  const StateTableCoverage coverage = engine_table_coverage(*engine, list);
  EXPECT_GT(coverage.listed_bytes, 0);
  EXPECT_EQ(coverage.allocated_bytes, coverage.listed_bytes);
  // Leaving any one table out of the list is caught by the coverage check.
  for (int drop = 0; drop < list.count; ++drop) {
    StateTableList partial;
    for (int i = 0; i < list.count; ++i) {
      if (i != drop) partial.items[partial.count++] = list.items[i];
    }
    const StateTableCoverage short_coverage = engine_table_coverage(*engine, partial);
    EXPECT_LT(short_coverage.listed_bytes, short_coverage.allocated_bytes) << "table " << list.items[drop].section;
  }
}

TEST_P(TablesPerAgent, EveryListedTableIsHashedAndSnapshotted) {
  auto engine = make_engine(small_config(GetParam()));
  for (int step = 0; step < 50; ++step) engine_step(*engine, nullptr);
  const std::string dir = testing::temp_dir("tables");
  const std::string path = dir + "/state.snap";
  ASSERT_TRUE(engine_write_snapshot(*engine, path.c_str()).is_ok());
  const uint64_t hash = engine_state_hash(*engine);

  StateTableList list;
  engine_tables(*engine, &list);
  SnapshotReader reader;
  ASSERT_TRUE(reader.open(path.c_str()).is_ok());
  ASSERT_EQ(reader.section_count(), 1 + list.count);  // the configuration, then each table in list order
  EXPECT_STREQ(reader.section(0).name, "config");
  for (int t = 0; t < list.count; ++t) EXPECT_STREQ(reader.section(1 + t).name, list.items[t].section);
  for (int t = 0; t < list.count; ++t) {
    const char* section = list.items[t].section;
    const SnapshotSectionView* view = nullptr;
    ASSERT_TRUE(reader.find_section(section, &view).is_ok()) << section;
    // Flip one byte of every field of the table in turn: the hash must move
    // each time, and restoring the snapshot must bring it back.
    struct Fields {
      unsigned char* data[64];
      int64_t bytes[64];
      int count = 0;
    } fields;
    list.items[t].fields(
        list.items[t].table,
        [](void* context, const char*, const void* data, int64_t bytes) {
          Fields& f = *static_cast<Fields*>(context);
          if (bytes > 0 && f.count < 64) {
            f.data[f.count] = static_cast<unsigned char*>(const_cast<void*>(data));
            f.bytes[f.count++] = bytes;
          }
        },
        &fields);
    ASSERT_GT(fields.count, 0) << section;
    for (int f = 0; f < fields.count; ++f) {
      unsigned char& byte = fields.data[f][fields.bytes[f] - 1];
      byte ^= 0x5a;
      EXPECT_NE(engine_state_hash(*engine), hash) << section << " field " << f;
      byte ^= 0x5a;
    }
    EXPECT_EQ(engine_state_hash(*engine), hash) << section;
    fields.data[0][0] ^= 0x5a;
    ASSERT_TRUE(engine_restore_snapshot(*engine, path.c_str()).is_ok()) << section;
    EXPECT_EQ(engine_state_hash(*engine), hash) << section;
  }
  std::string command = "rm -rf " + dir;
  EXPECT_EQ(std::system(command.c_str()), 0);
}

TEST_P(TablesPerAgent, ArenasHoldExactlyThePlan) {
  auto engine = make_engine(small_config(GetParam()));
  int arenas = 0;
  engine->arenas.for_each([&](const char* name, const Arena& arena) {
    // The plan is the budget: the peak, scratch frames included (the last
    // allocation is not padded; the plan counts it padded).
    EXPECT_EQ(align_up(arena.peak_bytes(), kArenaAlignment), engine->plan.bytes_for(name)) << "arena " << name;
    EXPECT_STREQ(arena.name(), name);
    ++arenas;
  });
  EXPECT_EQ(arenas, 7);
}

INSTANTIATE_TEST_SUITE_P(Agents, TablesPerAgent, ::testing::Values("online", "offline", "gradalign", "nsa", "mborl", "cql", "bcq"),
                         [](const ::testing::TestParamInfo<const char*>& param_info) { return std::string(param_info.param); });

TEST(Tables, AgentNamesRoundTripAndUnknownNamesAreRefused) {
  for (int i = 0; i < kAgentCount; ++i) {
    AgentKind kind;
    ASSERT_TRUE(parse_agent(kAgentNames[i], &kind));
    EXPECT_STREQ(agent_name(kind), kAgentNames[i]);
  }
  AgentKind kind;
  EXPECT_FALSE(parse_agent("dqn", &kind));
  RunConfig config = small_config("online");
  std::snprintf(config.run.agent, sizeof(config.run.agent), "%s", "dqn");
  Engine engine;
  const Status status = engine_init(config, true, &engine);
  ASSERT_FALSE(status.is_ok());
  EXPECT_NE(std::strstr(status.message(), "unknown agent 'dqn'"), nullptr) << status.message();
}

}  // namespace
}  // namespace maorl
