// libFuzzer target for the snapshot reader (core/snapshot.h,
// SnapshotReader::open_bytes) and the engine restore behind it
// (harness/engine/engine.h, engine_restore_snapshot and snapshot_read_config).
//
// The first input byte picks a mode:
//   0  the rest is handed to open_bytes as it is: the container checks
//      (magic, version, header checksum, trailer, section bounds, section
//      checksums) must refuse every corruption without reading out of bounds.
//   1  the rest is "resealed" first: the header's version and config hash are
//      set to those of a small online-agent engine, the header and every
//      section checksum are recomputed and the trailer rewritten, so the
//      mutation reaches what checksums normally guard: the state-table
//      decoder (read_state_section), the configuration text of the snapshot,
//      and the engine's consistency checks after a restore.
//   2  the rest is an edit script applied to a real snapshot of a GradAlign
//      engine (true rollout MDP, so no model training) taken in memory at
//      start-up, and the result is resealed as in mode 1; this reaches the
//      aligner sections and aligner_after_restore. An edit script
//      keeps the inputs small although that snapshot is about 1 MB (its
//      aligner state is sized by the 11870 dataset rows of v0). Each edit
//      is u32 offset | u8 op | u8 length | bytes, op % 3 = overwrite,
//      insert, delete.
// Resealed images reach the engine through an in-memory file (memfd), so no
// iteration writes to disk; the one start-up snapshot goes to /dev/shm.
//
// tests/test_harness_corpus.cpp includes this file with
// MAORL_FUZZ_NO_ENTRY defined and replays tests/corpus/fuzz_snapshot/.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <sys/mman.h>
#include <unistd.h>

#include "core/hash.h"
#include "core/snapshot.h"
#include "harness/engine/engine.h"
#include "harness/engine/run_config.h"

#include "tests/fuzz/fuzz_check.h"

namespace maorl::fuzz {

inline constexpr const char kSnapshotSourceName[] = "fuzz.snap";
inline constexpr int kSnapshotModes = 3;
inline constexpr uint64_t kSnapshotHeaderBytes = 48;

// The run configurations of the two engines mode 1 and 2 restore into; small
// capacities keep their snapshots (and so the seed corpus) a few kilobytes.
inline RunConfig fuzz_engine_config(int mode) {
  RunConfig config;
  std::snprintf(config.run.env, sizeof(config.run.env), "v0");
  apply_layout_defaults(&config);
  std::snprintf(config.run.agent, sizeof(config.run.agent), "%s", mode == 1 ? "online" : "gradalign");
  config.run.seed = 7;
  config.run.episodes = 2;
  config.dqn.hidden = 8;
  config.dqn.batch_size = 8;
  config.dqn.replay_capacity = 48;
  config.dqn.learning_starts = 8;
  std::snprintf(config.align.rollout_mdp, sizeof(config.align.rollout_mdp), "true");
  config.align.ring_capacity = 32;
  config.align.ood_capacity = 16;
  config.align.iterations = 1;
  return config;
}

// One engine per mode, built on first use and kept: a restore overwrites
// every state table before anything reads it, so earlier inputs cannot leak
// into later ones.
inline Engine& fuzz_engine(int mode) {
  static Engine* engines[kSnapshotModes] = {nullptr, nullptr, nullptr};
  if (engines[mode] == nullptr) {
    engines[mode] = new Engine();
    const Status status = engine_init(fuzz_engine_config(mode), true, engines[mode]);
    if (!status.is_ok()) std::fprintf(stderr, "fuzz engine: %s\n", status.message());
    MAORL_FUZZ_CHECK(status.is_ok(), "the fuzz engine does not initialise");
  }
  return *engines[mode];
}

inline void store_u32(unsigned char* p, uint32_t v) { std::memcpy(p, &v, 4); }
inline void store_u64(unsigned char* p, uint64_t v) { std::memcpy(p, &v, 8); }
inline uint32_t load_u32(const unsigned char* p) {
  uint32_t v;
  std::memcpy(&v, p, 4);
  return v;
}
inline uint64_t load_u64(const unsigned char* p) {
  uint64_t v;
  std::memcpy(&v, p, 8);
  return v;
}

// Rewrites `image` (header, sections, optional old trailer) into `out` with
// every checksum correct: sections are kept while they fit, a section that
// claims more bytes than remain is shortened to what remains, a section
// whose name repeats an earlier one is dropped, and the section count and
// trailer are set to match. Returns the new size.
inline uint64_t reseal_snapshot(const unsigned char* image, uint64_t bytes, uint64_t config_hash, unsigned char* out,
                                uint64_t capacity) {
  if (bytes < kSnapshotHeaderBytes || capacity < bytes + 24) return 0;  // at most one checksum and the trailer are added
  std::memcpy(out, image, kSnapshotHeaderBytes);
  std::memcpy(out, "MAORLSNP", 8);
  store_u32(out + 8, kSnapshotFormatVersion);
  store_u64(out + 16, config_hash);
  uint32_t declared = load_u32(image + 12);
  if (declared > (uint32_t)kSnapshotMaxSections) declared = (uint32_t)kSnapshotMaxSections;
  uint64_t in = kSnapshotHeaderBytes;
  uint64_t at = kSnapshotHeaderBytes;
  uint32_t kept = 0;
  uint64_t kept_offset[kSnapshotMaxSections];
  uint32_t kept_name_length[kSnapshotMaxSections];
  while (kept < declared && bytes - in >= 12) {
    const uint32_t name_length = load_u32(image + in);
    if (name_length == 0 || name_length >= 64 || bytes - in - 4 < (uint64_t)name_length + 8) break;
    uint64_t payload_bytes = load_u64(image + in + 4 + name_length);
    const uint64_t room = bytes - in - 12 - name_length;
    if (payload_bytes > room) payload_bytes = room;
    const uint64_t section_bytes = 12 + name_length + payload_bytes;
    const uint64_t next = in + section_bytes + (bytes - in - section_bytes >= 8 ? 8 : bytes - in - section_bytes);
    // A repeated name is refused by the reader; drop the repeat instead.
    // The reader compares names as C strings, so a NUL ends a name early.
    const char* name = reinterpret_cast<const char*>(image + in + 4);
    const size_t name_chars = strnlen(name, name_length);
    bool repeated = false;
    for (uint32_t k = 0; k < kept; ++k) {
      const char* other = reinterpret_cast<const char*>(out + kept_offset[k] + 4);
      repeated = repeated || (strnlen(other, kept_name_length[k]) == name_chars && std::memcmp(other, name, name_chars) == 0);
    }
    if (repeated) {
      in = next;
      --declared;
      continue;
    }
    kept_offset[kept] = at;
    kept_name_length[kept] = name_length;
    std::memmove(out + at, image + in, section_bytes);
    store_u64(out + at + 4 + name_length, payload_bytes);
    Hasher hasher;
    hasher.update(out + at, (size_t)section_bytes);
    store_u64(out + at + section_bytes, hasher.digest());
    at += section_bytes + 8;
    // The old checksum (if there was room for one) is skipped over.
    in = next;
    ++kept;
  }
  store_u32(out + 12, kept);
  store_u64(out + 40, hash_bytes(out, 40));
  std::memcpy(out + at, "MAORLEND", 8);
  store_u64(out + at + 8, at + 16);
  return at + 16;
}

inline constexpr uint64_t kSnapshotImageCapacity = 1 << 21;

// The GradAlign engine's snapshot after 60 steps (so its rollout ring holds
// rows and the aligner has stepped), taken once; mode 2 edits it.
struct PristineImage {
  unsigned char* bytes = nullptr;
  uint64_t size = 0;
};
inline const PristineImage& gradalign_pristine_image() {
  static PristineImage image;
  if (image.bytes != nullptr) return image;
  Engine& engine = fuzz_engine(2);
  for (int step = 0; step < 60; ++step) {
    EpisodeMetrics metrics;
    engine_step(engine, &metrics);
  }
  char path[96];
  std::snprintf(path, sizeof(path), "/dev/shm/maorl_fuzz_snapshot_%d.snap", (int)getpid());
  Status status = engine_write_snapshot(engine, path);
  MAORL_FUZZ_CHECK(status.is_ok(), "the start-up GradAlign snapshot cannot be written to /dev/shm");
  FILE* file = std::fopen(path, "rb");
  MAORL_FUZZ_CHECK(file != nullptr, "the start-up GradAlign snapshot cannot be read back");
  image.bytes = static_cast<unsigned char*>(std::malloc(kSnapshotImageCapacity));
  image.size = std::fread(image.bytes, 1, kSnapshotImageCapacity, file);
  std::fclose(file);
  ::unlink(path);
  MAORL_FUZZ_CHECK(image.size > 0 && image.size < kSnapshotImageCapacity / 2, "unexpected GradAlign snapshot size");
  return image;
}

// Applies the edit script `script` to the pristine image into `out`.
inline uint64_t apply_edit_script(const PristineImage& pristine, const unsigned char* script, uint64_t script_bytes,
                                  unsigned char* out, uint64_t capacity) {
  uint64_t n = pristine.size;
  std::memcpy(out, pristine.bytes, n);
  const unsigned char* p = script;
  const unsigned char* end = script + script_bytes;
  while (end - p >= 6) {
    const uint64_t offset = load_u32(p) % (n + 1);
    const int op = p[4] % 3;
    const uint64_t length = p[5];
    p += 6;
    const uint64_t available = (uint64_t)(end - p);
    if (op == 0) {
      uint64_t k = length < available ? length : available;
      if (k > n - offset) k = n - offset;
      std::memcpy(out + offset, p, k);
      p += k;
    } else if (op == 1) {
      uint64_t k = length < available ? length : available;
      if (k > capacity - n) k = capacity - n;
      std::memmove(out + offset + k, out + offset, n - offset);
      std::memcpy(out + offset, p, k);
      n += k;
      p += k;
    } else {
      const uint64_t k = length < n - offset ? length : n - offset;
      std::memmove(out + offset, out + offset + k, n - offset - k);
      n -= k;
    }
  }
  return n;
}

inline Status fuzz_snapshot_one(const uint8_t* data, size_t size) {
  if (size == 0) return Status::ok();
  const int mode = data[0] % kSnapshotModes;
  const unsigned char* image = data + 1;
  uint64_t bytes = size - 1;

  static unsigned char edited[kSnapshotImageCapacity];
  static unsigned char resealed[kSnapshotImageCapacity];
  if (mode == 2) {
    bytes = apply_edit_script(gradalign_pristine_image(), image, bytes, edited, sizeof(edited) - 64);
    image = edited;
  }
  if (mode != 0) {
    bytes = reseal_snapshot(image, bytes, fuzz_engine(mode).config_hash, resealed, sizeof(resealed));
    if (bytes == 0) return Status::error("'%s' is too short to reseal", kSnapshotSourceName);
    image = resealed;
  }

  SnapshotReader reader;
  Status status = reader.open_bytes(image, bytes, kSnapshotSourceName);
  if (mode != 0) MAORL_FUZZ_CHECK(status.is_ok(), "a resealed image fails the container checks");
  if (!status.is_ok()) return status;
  for (int i = 0; i < reader.section_count(); ++i) {
    const SnapshotSectionView& view = reader.section(i);
    MAORL_FUZZ_CHECK(view.payload >= image && view.payload + view.payload_bytes <= image + bytes,
                     "a section's payload lies outside the image");
    const SnapshotSectionView* found = nullptr;
    MAORL_FUZZ_CHECK(reader.find_section(view.name, &found).is_ok() && found == &view, "find_section misses a section");
  }
  if (mode == 0) return status;

  // The engine reads snapshots by path: hand it the image in memory.
  const int fd = memfd_create("fuzz.snap", MFD_CLOEXEC);
  MAORL_FUZZ_CHECK(fd >= 0, "memfd_create failed");
  uint64_t done = 0;
  while (done < bytes) {
    const ssize_t n = ::write(fd, image + done, (size_t)(bytes - done));
    MAORL_FUZZ_CHECK(n > 0, "writing the memfd failed");
    done += (uint64_t)n;
  }
  char path[64];
  std::snprintf(path, sizeof(path), "/proc/self/fd/%d", fd);
  Engine& engine = fuzz_engine(mode);
  status = engine_restore_snapshot(engine, path);
  if (status.is_ok()) {
    // Only an image whose recorded state hash matches the restored state is
    // accepted, so the engine must now be in exactly that state.
    MAORL_FUZZ_CHECK(engine_state_hash(engine) == reader.state_hash(), "restored state differs from its header");
  }
  static RunConfig config;
  const Status config_status = snapshot_read_config(path, &config);
  ::close(fd);
  return status.is_ok() ? config_status : status;
}

}  // namespace maorl::fuzz

#ifndef MAORL_FUZZ_NO_ENTRY
// Building the engines and the GradAlign image takes seconds under the
// sanitizers; doing it here keeps it out of the per-input timeout.
extern "C" int LLVMFuzzerInitialize(int*, char***) {
  (void)maorl::fuzz::fuzz_engine(1);
  (void)maorl::fuzz::gradalign_pristine_image();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  (void)maorl::fuzz::fuzz_snapshot_one(data, size);
  return 0;
}
#endif
