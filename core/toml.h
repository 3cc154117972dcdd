// toml++ (Debian's header-only package) as every reader of TOML includes it:
// no exceptions (the engine is built without them), no formatters, and its
// own warnings silenced, since -Werror would otherwise stop on them.
#pragma once

#define TOML_EXCEPTIONS 0
#define TOML_HEADER_ONLY 1
#define TOML_ENABLE_FORMATTERS 0
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wnull-dereference"
#pragma GCC diagnostic ignored "-Wdouble-promotion"
#include <toml++/toml.h>
#pragma GCC diagnostic pop
