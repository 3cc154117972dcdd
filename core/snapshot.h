// Binary snapshots: a versioned little-endian container of named sections.
//
// File layout (all integers little-endian; see docs/architecture.md):
//   header   magic "MAORLSNP" | u32 format_version | u32 section_count |
//            u64 config_hash | u64 step | u64 state_hash | u64 header_checksum
//   section  u32 name_length | name bytes | u64 payload_bytes | payload |
//            u64 payload_checksum            (repeated section_count times)
//   trailer  magic "MAORLEND" | u64 file_bytes
// Checksums are XXH3-64 (header: over the 40 bytes before it; section: over
// its payload). A state-table section's payload is a sequence of field
// records: u16 name_length | name | u8 type_tag | u64 count | raw elements.
//
// Writing is atomic: everything goes to "<path>.tmp", which is fsynced,
// renamed over <path>, and the directory fsynced. A crash at any point leaves
// either the old file or the complete new one, never a half-written file
// under the final name. The writer uses a fixed internal buffer and POSIX
// I/O, so it performs no heap allocation.
#pragma once

#include <cstdint>
#include <cstring>

#include "core/hash.h"
#include "core/state_table.h"
#include "core/status.h"

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "snapshots are written in host order, which must be little-endian");

namespace maorl {

inline constexpr uint32_t kSnapshotFormatVersion = 1;
inline constexpr int kSnapshotMaxSections = 64;
inline constexpr int kSnapshotPathCapacity = 4096;

class SnapshotWriter {
 public:
  SnapshotWriter() = default;
  ~SnapshotWriter();
  SnapshotWriter(const SnapshotWriter&) = delete;
  SnapshotWriter& operator=(const SnapshotWriter&) = delete;

  Status open(const char* path, uint32_t section_count, uint64_t config_hash, uint64_t step, uint64_t state_hash);
  Status begin_section(const char* name, uint64_t payload_bytes);
  Status write(const void* data, uint64_t bytes);
  Status end_section();
  // Flushes, fsyncs and renames the temporary file over the final path.
  Status commit();
  // Removes the temporary file; the previous file at the final path stays.
  void abort();

 private:
  Status write_raw(const void* data, uint64_t bytes);
  Status flush();

  int fd_ = -1;
  char final_path_[kSnapshotPathCapacity] = {0};
  char temp_path_[kSnapshotPathCapacity] = {0};
  uint32_t sections_declared_ = 0;
  uint32_t sections_written_ = 0;
  bool in_section_ = false;
  uint64_t section_declared_bytes_ = 0;
  uint64_t section_written_bytes_ = 0;
  uint64_t file_bytes_ = 0;
  Hasher section_hasher_;
  static constexpr int kBufferBytes = 1 << 16;
  unsigned char buffer_[kBufferBytes];
  int buffered_ = 0;
};

struct SnapshotSectionView {
  char name[64];
  const unsigned char* payload;
  uint64_t payload_bytes;
};

// Reads and fully validates a snapshot file at open(); after a successful
// open every section's bounds and checksum are known good.
class SnapshotReader {
 public:
  SnapshotReader() = default;
  ~SnapshotReader();
  SnapshotReader(const SnapshotReader&) = delete;
  SnapshotReader& operator=(const SnapshotReader&) = delete;

  Status open(const char* path);
  // Validates an in-memory image (the file reader and the fuzz targets use it).
  Status open_bytes(const unsigned char* data, uint64_t bytes, const char* source_name);

  uint64_t config_hash() const { return config_hash_; }
  uint64_t step() const { return step_; }
  uint64_t state_hash() const { return state_hash_; }
  int section_count() const { return section_count_; }
  const SnapshotSectionView& section(int i) const { return sections_[i]; }
  Status find_section(const char* name, const SnapshotSectionView** out) const;
  const char* source_name() const { return source_name_; }

 private:
  unsigned char* owned_ = nullptr;
  uint64_t bytes_ = 0;
  uint64_t config_hash_ = 0;
  uint64_t step_ = 0;
  uint64_t state_hash_ = 0;
  int section_count_ = 0;
  SnapshotSectionView sections_[kSnapshotMaxSections] = {};
  char source_name_[kSnapshotPathCapacity] = {0};
};

// ---- state tables <-> sections -----------------------------------------------

// Copies a name read from a file into `out` for an error message, showing
// bytes that are not printable ASCII as '?', so a corrupt file cannot put
// line breaks or terminal control codes into a message (found by
// tests/fuzz/fuzz_snapshot).
inline void printable_name_for_message(const unsigned char* bytes, uint64_t length, char (&out)[64]) {
  const uint64_t n = length < sizeof(out) - 1 ? length : sizeof(out) - 1;
  for (uint64_t i = 0; i < n; ++i) out[i] = bytes[i] >= 0x20 && bytes[i] < 0x7f ? (char)bytes[i] : '?';
  out[n] = '\0';
}

template <typename State>
uint64_t state_section_bytes(const State& state) {
  uint64_t bytes = 0;
  state.visit([&](const char* name, const auto* data, int64_t count) {
    using T = std::remove_cv_t<std::remove_pointer_t<decltype(data)>>;
    bytes += 2 + std::strlen(name) + 1 + 8 + (uint64_t)count * sizeof(T);
  });
  return bytes;
}

// `section_name` defaults to the state table's name; components with two
// instances (the training and the evaluation environment) pass their own.
template <typename State>
Status write_state_section(SnapshotWriter& writer, const State& state, const char* section_name = State::kSectionName) {
  MAORL_TRY(writer.begin_section(section_name, state_section_bytes(state)));
  Status status;
  state.visit([&](const char* name, const auto* data, int64_t count) {
    using T = std::remove_cv_t<std::remove_pointer_t<decltype(data)>>;
    if (!status.is_ok()) return;
    const uint16_t name_length = (uint16_t)std::strlen(name);
    const uint8_t tag = state_type_tag<T>();
    const uint64_t count_u = (uint64_t)count;
    status = writer.write(&name_length, 2);
    if (status.is_ok()) status = writer.write(name, name_length);
    if (status.is_ok()) status = writer.write(&tag, 1);
    if (status.is_ok()) status = writer.write(&count_u, 8);
    if (status.is_ok()) status = writer.write(data, count_u * sizeof(T));
  });
  MAORL_TRY(status);
  return writer.end_section();
}

// Copies a section into an allocated state table, refusing any difference in
// field names, order, types or counts (a snapshot of another configuration).
template <typename State>
Status read_state_section(const SnapshotReader& reader, State& state, const char* section_name = State::kSectionName) {
  const SnapshotSectionView* view = nullptr;
  MAORL_TRY(reader.find_section(section_name, &view));
  const unsigned char* cursor = view->payload;
  const unsigned char* end = view->payload + view->payload_bytes;
  Status status;
  state.visit([&](const char* name, auto* data, int64_t count) {
    using T = std::remove_cv_t<std::remove_pointer_t<decltype(data)>>;
    if (!status.is_ok()) return;
    uint16_t name_length = 0;
    if (end - cursor < 2) {
      status = Status::error("section '%s' ends before field '%s'", section_name, name);
      return;
    }
    std::memcpy(&name_length, cursor, 2);
    cursor += 2;
    if ((uint64_t)(end - cursor) < (uint64_t)name_length + 9) {
      status = Status::error("section '%s' ends inside field '%s'", section_name, name);
      return;
    }
    if (name_length != std::strlen(name) || std::memcmp(cursor, name, name_length) != 0) {
      char stored[64];
      printable_name_for_message(cursor, name_length, stored);
      status = Status::error("section '%s' has field '%s' where '%s' was expected (snapshot of a different engine version)",
                             section_name, stored, name);
      return;
    }
    cursor += name_length;
    const uint8_t tag = *cursor++;
    uint64_t stored_count = 0;
    std::memcpy(&stored_count, cursor, 8);
    cursor += 8;
    if (tag != state_type_tag<T>()) {
      status = Status::error("section '%s' field '%s' has type tag %u, expected %u", section_name, name,
                             (unsigned)tag, (unsigned)state_type_tag<T>());
      return;
    }
    if (stored_count != (uint64_t)count) {
      status = Status::error("section '%s' field '%s' holds %llu elements but this configuration needs %lld "
                             "(snapshot of a different configuration)",
                             section_name, name, (unsigned long long)stored_count, (long long)count);
      return;
    }
    const uint64_t bytes = stored_count * sizeof(T);
    if ((uint64_t)(end - cursor) < bytes) {
      status = Status::error("section '%s' ends inside the data of field '%s'", section_name, name);
      return;
    }
    std::memcpy(data, cursor, bytes);
    cursor += bytes;
  });
  MAORL_TRY(status);
  if (cursor != end) return Status::error("section '%s' has %lld unexpected trailing bytes", section_name, (long long)(end - cursor));
  return Status::ok();
}

// Feeds a state table into the state hash in the same field order and with
// the same names as its snapshot section, so "hashed" and "snapshotted" are
// the same set of bytes.
template <typename State>
void hash_state(Hasher& hasher, const State& state, const char* section_name = State::kSectionName) {
  hasher.update(section_name, std::strlen(section_name));
  state.visit([&](const char* name, const auto* data, int64_t count) {
    using T = std::remove_cv_t<std::remove_pointer_t<decltype(data)>>;
    hasher.update(name, std::strlen(name));
    hasher.update_value(count);
    hasher.update(data, (size_t)count * sizeof(T));
  });
}

}  // namespace maorl
