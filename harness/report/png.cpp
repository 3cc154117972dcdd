#include "harness/report/png.h"

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fcntl.h>
#include <spawn.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>
#include <vector>

extern char** environ;

namespace maorl {

std::string png_converter() {
  const char* path = std::getenv("PATH");
  if (path == nullptr) return "";
  const std::string dirs = path;
  size_t start = 0;
  while (start <= dirs.size()) {
    size_t colon = dirs.find(':', start);
    if (colon == std::string::npos) colon = dirs.size();
    const std::string dir = colon > start ? dirs.substr(start, colon - start) : ".";
    const std::string candidate = dir + "/rsvg-convert";
    struct stat info;
    if (::stat(candidate.c_str(), &info) == 0 && S_ISREG(info.st_mode) && ::access(candidate.c_str(), X_OK) == 0) {
      return candidate;
    }
    start = colon + 1;
  }
  return "";
}

std::string png_path_for(const std::string& svg_path) {
  const size_t n = svg_path.size();
  if (n >= 4 && svg_path.compare(n - 4, 4, ".svg") == 0) return svg_path.substr(0, n - 4) + ".png";
  return svg_path + ".png";
}

Status svg_to_png(const std::string& converter, const std::string& svg_path, std::string* png_path) {
  *png_path = png_path_for(svg_path);
  const std::string temp = *png_path + ".tmp";
  // A relative name that starts with '-' must not read as an option.
  const std::string input = svg_path.empty() || svg_path[0] == '/' ? svg_path : "./" + svg_path;
  const std::string output = temp[0] == '/' ? temp : "./" + temp;
  std::vector<std::string> args = {converter, "--format", "png", "--output", output, input};
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  // No shell (the paths may hold any character); the child's stdout goes to
  // /dev/null, its stderr stays ours so a rendering problem is visible.
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
  pid_t pid = -1;
  const int spawned = posix_spawn(&pid, converter.c_str(), &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (spawned != 0) return Status::error("cannot start '%s': %s", converter.c_str(), std::strerror(spawned));
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) return Status::error("waiting for '%s' failed: %s", converter.c_str(), std::strerror(errno));
  }
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    ::unlink(temp.c_str());
    return Status::error("'%s' could not convert '%s' to PNG (exit status %d)", converter.c_str(), svg_path.c_str(),
                         WIFEXITED(status) ? WEXITSTATUS(status) : -1);
  }
  if (::rename(temp.c_str(), png_path->c_str()) != 0) {
    const int saved = errno;
    ::unlink(temp.c_str());
    return Status::error("cannot move '%s' into place: %s", png_path->c_str(), std::strerror(saved));
  }
  return Status::ok();
}

}  // namespace maorl
