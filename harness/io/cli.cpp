#include "harness/io/cli.h"

#include <cstdarg>
#include <cstdio>

namespace maorl {

int cli_error(int exit_code, const Status& status) {
  std::fprintf(stderr, "maorl: error: %s\n", status.message());
  return exit_code;
}

int cli_errorf(int exit_code, const char* format, ...) {
  char message[1024];
  va_list args;
  va_start(args, format);
  std::vsnprintf(message, sizeof(message), format, args);
  va_end(args);
  std::fprintf(stderr, "maorl: error: %s\n", message);
  return exit_code;
}

}  // namespace maorl
