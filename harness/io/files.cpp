#include "harness/io/files.h"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <sys/stat.h>
#include <unistd.h>

namespace maorl {

bool path_exists(const std::string& path) {
  struct stat info;
  return ::stat(path.c_str(), &info) == 0;
}

Status make_dirs(const std::string& path) {
  size_t start = 0;
  while (start <= path.size()) {
    size_t slash = path.find('/', start);
    if (slash == std::string::npos) slash = path.size();
    const std::string partial = path.substr(0, slash);
    if (!partial.empty() && !path_exists(partial) && ::mkdir(partial.c_str(), 0755) != 0 && errno != EEXIST) {
      return Status::error("cannot create folder '%s': %s", partial.c_str(), std::strerror(errno));
    }
    start = slash + 1;
  }
  return Status::ok();
}

Status write_file_atomic(const std::string& path, const std::string& text) {
  const std::string temp = path + ".tmp";
  FILE* f = std::fopen(temp.c_str(), "wb");
  if (f == nullptr) return Status::error("cannot write '%s': %s", temp.c_str(), std::strerror(errno));
  const bool written = std::fwrite(text.data(), 1, text.size(), f) == text.size();
  const bool flushed = std::fflush(f) == 0 && ::fsync(fileno(f)) == 0;
  std::fclose(f);
  if (!written || !flushed) {
    ::unlink(temp.c_str());
    return Status::error("cannot write '%s' (disk full?)", path.c_str());
  }
  if (::rename(temp.c_str(), path.c_str()) != 0) {
    const int saved = errno;
    ::unlink(temp.c_str());
    return Status::error("cannot move '%s' into place: %s", path.c_str(), std::strerror(saved));
  }
  return Status::ok();
}

bool read_text_file(const std::string& path, std::string* text) {
  text->clear();
  FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) return false;
  char buffer[8192];
  size_t n;
  while ((n = std::fread(buffer, 1, sizeof(buffer), f)) > 0) text->append(buffer, n);
  const bool ok = std::ferror(f) == 0;
  std::fclose(f);
  return ok;
}

std::vector<std::string> split_csv_line(const std::string& line) {
  std::vector<std::string> cells(1);
  for (char c : line) {
    if (c == ',') {
      cells.emplace_back();
    } else if (c != '\n' && c != '\r') {
      cells.back().push_back(c);
    }
  }
  return cells;
}

}  // namespace maorl
