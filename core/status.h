// Errors as values. The engine is compiled without exceptions, so every
// operation that can fail on bad input or a full disk returns a Status (or a
// Result<T>) carrying a message a user can act on. Programmer errors are
// assertions (MAORL_ASSERT), never Status: the two must not be confused.
#pragma once

#include <cstdarg>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <utility>

namespace maorl {

// A Status owns a fixed-size message buffer so that creating, copying and
// returning one never touches the heap (the step loop must stay allocation
// free even on its error paths).
class Status {
 public:
  static constexpr int kMessageCapacity = 320;

  Status() = default;
  static Status ok() { return Status(); }

  // printf-style constructor for errors.
  [[gnu::format(printf, 1, 2)]] static Status error(const char* fmt, ...) {
    Status s;
    s.ok_ = false;
    va_list args;
    va_start(args, fmt);
    std::vsnprintf(s.message_, kMessageCapacity, fmt, args);
    va_end(args);
    return s;
  }

  bool is_ok() const { return ok_; }
  explicit operator bool() const { return ok_; }
  const char* message() const { return ok_ ? "ok" : message_; }

  // Prefixes context ("loading snapshot 'x': ") to an existing error.
  [[gnu::format(printf, 2, 3)]] Status& with_context(const char* fmt, ...) {
    if (ok_) return *this;
    char prefix[kMessageCapacity];
    va_list args;
    va_start(args, fmt);
    std::vsnprintf(prefix, kMessageCapacity, fmt, args);
    va_end(args);
    // Join as "prefix: message", cutting the tail if it does not fit.
    char joined[kMessageCapacity];
    const size_t prefix_length = std::strlen(prefix);
    size_t used = 0;
    for (size_t i = 0; i < prefix_length && used + 1 < (size_t)kMessageCapacity; ++i) joined[used++] = prefix[i];
    const char separator[] = ": ";
    for (size_t i = 0; i < 2 && used + 1 < (size_t)kMessageCapacity; ++i) joined[used++] = separator[i];
    for (size_t i = 0; message_[i] != '\0' && used + 1 < (size_t)kMessageCapacity; ++i) joined[used++] = message_[i];
    joined[used] = '\0';
    std::memcpy(message_, joined, kMessageCapacity);
    return *this;
  }

 private:
  bool ok_ = true;
  char message_[kMessageCapacity] = {0};
};

// A value or an error. T must be default constructible (all engine value
// types are plain structs or pointers).
template <typename T>
class Result {
 public:
  Result(T value) : value_(std::move(value)) {}  // NOLINT: implicit by design
  Result(Status status) : status_(status) {      // NOLINT: implicit by design
    if (status_.is_ok()) status_ = Status::error("internal: Result built from an ok Status without a value");
  }
  bool is_ok() const { return status_.is_ok(); }
  const Status& status() const { return status_; }
  T& value() { return value_; }
  const T& value() const { return value_; }

 private:
  T value_{};
  Status status_;
};

[[noreturn]] inline void assert_fail(const char* expr, const char* file, int line) {
  std::fprintf(stderr, "maorl: internal assertion failed: %s (%s:%d)\n", expr, file, line);
  std::abort();
}

}  // namespace maorl

// Assertions stay on in release builds: they guard invariants whose violation
// would silently corrupt an experiment, which is worse than a crash.
#define MAORL_ASSERT(expr) ((expr) ? (void)0 : ::maorl::assert_fail(#expr, __FILE__, __LINE__))

#define MAORL_TRY(expr)                          \
  do {                                           \
    ::maorl::Status maorl_try_status_ = (expr);  \
    if (!maorl_try_status_.is_ok()) return maorl_try_status_; \
  } while (0)
