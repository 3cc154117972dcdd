#include "core/snapshot.h"

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

namespace maorl {

static constexpr char kMagic[8] = {'M', 'A', 'O', 'R', 'L', 'S', 'N', 'P'};
static constexpr char kEndMagic[8] = {'M', 'A', 'O', 'R', 'L', 'E', 'N', 'D'};
static constexpr int kHeaderBytes = 48;

// ---- writer -------------------------------------------------------------------

SnapshotWriter::~SnapshotWriter() {
  if (fd_ >= 0) abort();
}

Status SnapshotWriter::open(const char* path, uint32_t section_count, uint64_t config_hash, uint64_t step,
                            uint64_t state_hash) {
  MAORL_ASSERT(fd_ < 0);
  if (std::snprintf(final_path_, sizeof(final_path_), "%s", path) >= (int)sizeof(final_path_) ||
      std::snprintf(temp_path_, sizeof(temp_path_), "%s.tmp", path) >= (int)sizeof(temp_path_)) {
    return Status::error("snapshot path is too long: '%s'", path);
  }
  if (section_count > (uint32_t)kSnapshotMaxSections) return Status::error("too many snapshot sections (%u)", section_count);
  fd_ = ::open(temp_path_, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0) return Status::error("cannot create snapshot file '%s': %s", temp_path_, std::strerror(errno));
  sections_declared_ = section_count;
  sections_written_ = 0;
  file_bytes_ = 0;
  buffered_ = 0;
  unsigned char header[kHeaderBytes];
  std::memcpy(header, kMagic, 8);
  const uint32_t version = kSnapshotFormatVersion;
  std::memcpy(header + 8, &version, 4);
  std::memcpy(header + 12, &section_count, 4);
  std::memcpy(header + 16, &config_hash, 8);
  std::memcpy(header + 24, &step, 8);
  std::memcpy(header + 32, &state_hash, 8);
  const uint64_t header_checksum = hash_bytes(header, 40);
  std::memcpy(header + 40, &header_checksum, 8);
  return write_raw(header, kHeaderBytes);
}

Status SnapshotWriter::begin_section(const char* name, uint64_t payload_bytes) {
  MAORL_ASSERT(fd_ >= 0 && !in_section_);
  if (sections_written_ >= sections_declared_) return Status::error("snapshot: more sections than declared");
  const uint32_t name_length = (uint32_t)std::strlen(name);
  MAORL_ASSERT(name_length > 0 && name_length < 64);
  MAORL_TRY(write_raw(&name_length, 4));
  MAORL_TRY(write_raw(name, name_length));
  MAORL_TRY(write_raw(&payload_bytes, 8));
  in_section_ = true;
  section_declared_bytes_ = payload_bytes;
  section_written_bytes_ = 0;
  // The checksum covers the section's name and length as well as its
  // payload, so no byte of a section escapes it.
  section_hasher_ = Hasher();
  section_hasher_.update(&name_length, 4);
  section_hasher_.update(name, name_length);
  section_hasher_.update(&payload_bytes, 8);
  return Status::ok();
}

Status SnapshotWriter::write(const void* data, uint64_t bytes) {
  MAORL_ASSERT(in_section_);
  section_hasher_.update(data, (size_t)bytes);
  section_written_bytes_ += bytes;
  MAORL_ASSERT(section_written_bytes_ <= section_declared_bytes_);
  return write_raw(data, bytes);
}

Status SnapshotWriter::end_section() {
  MAORL_ASSERT(in_section_);
  MAORL_ASSERT(section_written_bytes_ == section_declared_bytes_);
  in_section_ = false;
  ++sections_written_;
  const uint64_t checksum = section_hasher_.digest();
  return write_raw(&checksum, 8);
}

Status SnapshotWriter::write_raw(const void* data, uint64_t bytes) {
  const unsigned char* p = static_cast<const unsigned char*>(data);
  file_bytes_ += bytes;
  while (bytes > 0) {
    if (buffered_ == kBufferBytes) MAORL_TRY(flush());
    const uint64_t room = (uint64_t)(kBufferBytes - buffered_);
    const uint64_t chunk = bytes < room ? bytes : room;
    std::memcpy(buffer_ + buffered_, p, (size_t)chunk);
    buffered_ += (int)chunk;
    p += chunk;
    bytes -= chunk;
  }
  return Status::ok();
}

Status SnapshotWriter::flush() {
  int offset = 0;
  while (offset < buffered_) {
    const ssize_t n = ::write(fd_, buffer_ + offset, (size_t)(buffered_ - offset));
    if (n < 0) {
      if (errno == EINTR) continue;
      return Status::error("cannot write snapshot file '%s': %s", temp_path_, std::strerror(errno));
    }
    offset += (int)n;
  }
  buffered_ = 0;
  return Status::ok();
}

Status SnapshotWriter::commit() {
  MAORL_ASSERT(fd_ >= 0 && !in_section_);
  Status status = Status::ok();
  if (sections_written_ != sections_declared_) {
    status = Status::error("snapshot: %u sections declared but %u written", sections_declared_, sections_written_);
  }
  if (status.is_ok()) {
    const uint64_t total = file_bytes_ + 16;
    status = write_raw(kEndMagic, 8);
    if (status.is_ok()) status = write_raw(&total, 8);
  }
  if (status.is_ok()) status = flush();
  if (status.is_ok() && ::fsync(fd_) != 0) {
    status = Status::error("cannot sync snapshot file '%s' to disk: %s", temp_path_, std::strerror(errno));
  }
  if (!status.is_ok()) {
    abort();
    return status;
  }
  ::close(fd_);
  fd_ = -1;
  if (::rename(temp_path_, final_path_) != 0) {
    const int saved = errno;
    ::unlink(temp_path_);
    return Status::error("cannot move snapshot into place at '%s': %s", final_path_, std::strerror(saved));
  }
  // Sync the directory so the rename itself survives a power loss.
  char directory[kSnapshotPathCapacity];
  std::snprintf(directory, sizeof(directory), "%s", final_path_);
  char* slash = std::strrchr(directory, '/');
  if (slash != nullptr) {
    *slash = '\0';
  } else {
    std::snprintf(directory, sizeof(directory), ".");
  }
  const int dir_fd = ::open(directory[0] ? directory : "/", O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir_fd >= 0) {
    ::fsync(dir_fd);
    ::close(dir_fd);
  }
  return Status::ok();
}

void SnapshotWriter::abort() {
  if (fd_ >= 0) {
    ::close(fd_);
    fd_ = -1;
    ::unlink(temp_path_);
  }
  in_section_ = false;
}

// ---- reader -------------------------------------------------------------------

SnapshotReader::~SnapshotReader() { std::free(owned_); }

Status SnapshotReader::open(const char* path) {
  std::snprintf(source_name_, sizeof(source_name_), "%s", path);
  const int fd = ::open(path, O_RDONLY | O_CLOEXEC);
  if (fd < 0) return Status::error("cannot open snapshot '%s': %s", path, std::strerror(errno));
  struct stat info;
  if (::fstat(fd, &info) != 0 || !S_ISREG(info.st_mode)) {
    ::close(fd);
    return Status::error("snapshot '%s' is not a regular file", path);
  }
  const uint64_t size = (uint64_t)info.st_size;
  std::free(owned_);
  owned_ = static_cast<unsigned char*>(std::malloc(size > 0 ? size : 1));
  if (owned_ == nullptr) {
    ::close(fd);
    return Status::error("snapshot '%s' (%llu bytes) does not fit in memory", path, (unsigned long long)size);
  }
  uint64_t done = 0;
  while (done < size) {
    const ssize_t n = ::read(fd, owned_ + done, (size_t)(size - done));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      ::close(fd);
      return Status::error("cannot read snapshot '%s': %s", path, n < 0 ? std::strerror(errno) : "unexpected end of file");
    }
    done += (uint64_t)n;
  }
  ::close(fd);
  return open_bytes(owned_, size, path);
}

// Section i at *cursor (name length, name, payload length, payload,
// checksum): checked against the end of the sections and the sections
// before it, then recorded in sections[i]; *cursor moves past it.
static Status read_section(const char* src, uint32_t i, const unsigned char*& cursor, const unsigned char* end,
                           SnapshotSectionView* sections) {
  if (end - cursor < 4) return Status::error("snapshot '%s' is truncated in section %u", src, i);
  uint32_t name_length = 0;
  std::memcpy(&name_length, cursor, 4);
  cursor += 4;
  if (name_length == 0 || name_length >= 64 || (uint64_t)(end - cursor) < (uint64_t)name_length + 8) {
    return Status::error("snapshot '%s' is corrupt in section %u header", src, i);
  }
  SnapshotSectionView& view = sections[i];
  std::memcpy(view.name, cursor, name_length);
  view.name[name_length] = '\0';
  char shown[64];  // the name as messages show it
  printable_name_for_message(cursor, name_length, shown);
  cursor += name_length;
  uint64_t payload_bytes = 0;
  std::memcpy(&payload_bytes, cursor, 8);
  cursor += 8;
  const unsigned char* section_start = cursor - 12 - name_length;
  if ((uint64_t)(end - cursor) < 8 || payload_bytes > (uint64_t)(end - cursor) - 8) {
    return Status::error("snapshot '%s' is truncated in section '%s'", src, shown);
  }
  view.payload = cursor;
  view.payload_bytes = payload_bytes;
  cursor += payload_bytes;
  uint64_t checksum = 0;
  std::memcpy(&checksum, cursor, 8);
  cursor += 8;
  Hasher hasher;
  hasher.update(section_start, (size_t)(view.payload - section_start) + (size_t)payload_bytes);
  if (hasher.digest() != checksum) {
    return Status::error("snapshot '%s' is corrupt: checksum mismatch in section '%s'", src, shown);
  }
  for (uint32_t j = 0; j < i; ++j) {
    if (std::strcmp(sections[j].name, view.name) == 0) return Status::error("snapshot '%s' repeats section '%s'", src, shown);
  }
  return Status::ok();
}

Status SnapshotReader::open_bytes(const unsigned char* data, uint64_t bytes, const char* source_name) {
  if (source_name != source_name_) std::snprintf(source_name_, sizeof(source_name_), "%s", source_name);
  const char* src = source_name_;
  section_count_ = 0;
  if (bytes < (uint64_t)kHeaderBytes + 16) {
    return Status::error("'%s' is not a maorl snapshot: only %llu bytes (truncated?)", src, (unsigned long long)bytes);
  }
  if (std::memcmp(data, kMagic, 8) != 0) return Status::error("'%s' is not a maorl snapshot (bad magic)", src);
  uint32_t version = 0, section_count = 0;
  std::memcpy(&version, data + 8, 4);
  std::memcpy(&section_count, data + 12, 4);
  uint64_t header_checksum = 0;
  std::memcpy(&header_checksum, data + 40, 8);
  if (hash_bytes(data, 40) != header_checksum) return Status::error("snapshot '%s' is corrupt: header checksum mismatch", src);
  if (version != kSnapshotFormatVersion) {
    return Status::error("snapshot '%s' has format version %u; this build reads version %u", src, version, kSnapshotFormatVersion);
  }
  if (section_count > (uint32_t)kSnapshotMaxSections) return Status::error("snapshot '%s' is corrupt: %u sections", src, section_count);
  std::memcpy(&config_hash_, data + 16, 8);
  std::memcpy(&step_, data + 24, 8);
  std::memcpy(&state_hash_, data + 32, 8);

  // The trailer must be present and must record exactly this file size:
  // this catches truncation at a section boundary.
  const unsigned char* trailer = data + bytes - 16;
  uint64_t recorded_bytes = 0;
  std::memcpy(&recorded_bytes, trailer + 8, 8);
  if (std::memcmp(trailer, kEndMagic, 8) != 0 || recorded_bytes != bytes) {
    return Status::error("snapshot '%s' is truncated or corrupt: end marker missing", src);
  }
  const unsigned char* end = data + bytes - 16;
  const unsigned char* cursor = data + kHeaderBytes;
  for (uint32_t i = 0; i < section_count; ++i) MAORL_TRY(read_section(src, i, cursor, end, sections_));
  if (cursor != end) return Status::error("snapshot '%s' is corrupt: %lld stray bytes after the last section", src, (long long)(end - cursor));
  section_count_ = (int)section_count;
  return Status::ok();
}

Status SnapshotReader::find_section(const char* name, const SnapshotSectionView** out) const {
  for (int i = 0; i < section_count_; ++i) {
    if (std::strcmp(sections_[i].name, name) == 0) {
      *out = &sections_[i];
      return Status::ok();
    }
  }
  *out = nullptr;
  return Status::error("snapshot '%s' has no section '%s' (written by a different agent or engine version)", source_name_, name);
}

}  // namespace maorl
