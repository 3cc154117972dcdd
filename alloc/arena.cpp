#include "alloc/arena.h"

#include <cstdio>
#include <cstdlib>

namespace maorl {

Arena::~Arena() {
  if (base_ != nullptr) ::operator delete(base_, std::align_val_t(kArenaAlignment));
}

Status Arena::init(const char* name, int64_t budget_bytes) {
  MAORL_ASSERT(base_ == nullptr);
  std::snprintf(name_, sizeof(name_), "%s", name);
  if (budget_bytes < 0) return Status::error("arena '%s': negative budget %lld bytes", name_, (long long)budget_bytes);
  budget_bytes = align_up(budget_bytes, kArenaAlignment);
  if (budget_bytes > 0) {
    base_ = static_cast<unsigned char*>(
        ::operator new((size_t)budget_bytes, std::align_val_t(kArenaAlignment), std::nothrow));
    if (base_ == nullptr) {
      return Status::error("arena '%s': the system refused %lld bytes at init", name_, (long long)budget_bytes);
    }
    // Touch every page now so a later first use cannot fail or stall, and
    // so the memory content is defined (zero) for the hash.
    std::memset(base_, 0, (size_t)budget_bytes);
  }
  budget_bytes_ = budget_bytes;
  used_bytes_ = 0;
  peak_bytes_ = 0;
  state_table_bytes_ = 0;
  return Status::ok();
}

Status Arena::allocate_bytes(int64_t bytes, void** out) {
  *out = nullptr;
  const int64_t start = align_up(used_bytes_, kArenaAlignment);
  const int64_t end = start + bytes;
  if (bytes < 0 || end > budget_bytes_) {
    return Status::error("arena '%s' is out of budget: requested %lld bytes with %lld of %lld already used",
                         name_, (long long)bytes, (long long)used_bytes_, (long long)budget_bytes_);
  }
  used_bytes_ = end;
  if (used_bytes_ > peak_bytes_) peak_bytes_ = used_bytes_;
  // An arena with a zero budget has no block at all: a zero-byte request
  // (an empty dataset, a table with no rows) gets a null pointer, never
  // null + offset or a memset on null, both undefined behaviour.
  if (base_ == nullptr) return Status::ok();
  unsigned char* p = base_ + start;
  std::memset(p, 0, (size_t)bytes);
  *out = p;
  return Status::ok();
}

void Arena::rewind(int64_t mark) {
  MAORL_ASSERT(mark >= 0 && mark <= used_bytes_);
  used_bytes_ = mark;
}

void MemoryPlan::add(const char* component, int64_t bytes) {
  for (int i = 0; i < count_; ++i) {
    if (std::strcmp(entries_[i].component, component) == 0) {
      entries_[i].bytes += bytes;
      return;
    }
  }
  MAORL_ASSERT(count_ < kMaxEntries);
  std::snprintf(entries_[count_].component, sizeof(entries_[count_].component), "%s", component);
  entries_[count_].bytes = bytes;
  ++count_;
}

int64_t MemoryPlan::bytes_for(const char* component) const {
  for (int i = 0; i < count_; ++i) {
    if (std::strcmp(entries_[i].component, component) == 0) return entries_[i].bytes;
  }
  return 0;
}

int64_t MemoryPlan::total_bytes() const {
  int64_t total = 0;
  for (int i = 0; i < count_; ++i) total += entries_[i].bytes;
  return total;
}

}  // namespace maorl
