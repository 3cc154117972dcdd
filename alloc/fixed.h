// Fixed-capacity views over arena memory. They never grow: capacity is set
// once from the configuration, and pushing past it is an assertion (the
// capacity was planned, so overflow is a programmer error).
#pragma once

#include <cstdint>
#include <span>

#include "alloc/arena.h"

namespace maorl {

template <typename T>
using Span = std::span<T>;

// A vector with a fixed capacity whose storage lives in an arena.
template <typename T>
class FixedVector {
 public:
  FixedVector() = default;
  Status init(Arena& arena, int64_t capacity) {
    capacity_ = capacity;
    size_ = 0;
    return arena.allocate(capacity, &data_);
  }
  // Adopts external storage (for example a state-table field).
  void adopt(T* data, int64_t capacity, int64_t size) {
    MAORL_ASSERT(size <= capacity);
    data_ = data;
    capacity_ = capacity;
    size_ = size;
  }
  void push_back(const T& value) {
    MAORL_ASSERT(size_ < capacity_);
    data_[size_++] = value;
  }
  void clear() { size_ = 0; }
  void resize(int64_t size) {
    MAORL_ASSERT(size >= 0 && size <= capacity_);
    size_ = size;
  }
  T& operator[](int64_t i) {
    MAORL_ASSERT(i >= 0 && i < size_);
    return data_[i];
  }
  const T& operator[](int64_t i) const {
    MAORL_ASSERT(i >= 0 && i < size_);
    return data_[i];
  }
  int64_t size() const { return size_; }
  int64_t capacity() const { return capacity_; }
  bool full() const { return size_ == capacity_; }
  T* data() { return data_; }
  const T* data() const { return data_; }
  Span<T> span() { return Span<T>(data_, (size_t)size_); }

 private:
  T* data_ = nullptr;
  int64_t capacity_ = 0;
  int64_t size_ = 0;
};

// A ring buffer of fixed capacity: pushing onto a full ring evicts the oldest
// element (FIFO replay, the rollout window X). Head and size are plain
// integers so that they can live in a state table and be snapshotted.
template <typename T>
class RingBuffer {
 public:
  RingBuffer() = default;
  Status init(Arena& arena, int64_t capacity) {
    MAORL_ASSERT(capacity > 0);
    capacity_ = capacity;
    head_ = 0;
    size_ = 0;
    return arena.allocate(capacity, &data_);
  }
  // Index of the slot the next push writes (the oldest element when full).
  int64_t next_slot() const { return (head_ + size_) % capacity_; }
  // Pushes value; returns true when an element was evicted (copied to *evicted).
  bool push(const T& value, T* evicted = nullptr) {
    if (size_ < capacity_) {
      data_[(head_ + size_) % capacity_] = value;
      ++size_;
      return false;
    }
    if (evicted != nullptr) *evicted = data_[head_];
    data_[head_] = value;
    head_ = (head_ + 1) % capacity_;
    return true;
  }
  // i = 0 is the oldest element.
  T& at(int64_t i) {
    MAORL_ASSERT(i >= 0 && i < size_);
    return data_[(head_ + i) % capacity_];
  }
  const T& at(int64_t i) const {
    MAORL_ASSERT(i >= 0 && i < size_);
    return data_[(head_ + i) % capacity_];
  }
  T& slot(int64_t physical) { return data_[physical]; }
  int64_t size() const { return size_; }
  int64_t capacity() const { return capacity_; }
  int64_t head() const { return head_; }
  void restore(int64_t head, int64_t size) {
    MAORL_ASSERT(head >= 0 && head < capacity_ && size >= 0 && size <= capacity_);
    head_ = head;
    size_ = size;
  }
  void clear() { head_ = 0; size_ = 0; }
  T* data() { return data_; }

 private:
  T* data_ = nullptr;
  int64_t capacity_ = 0;
  int64_t head_ = 0;
  int64_t size_ = 0;
};

}  // namespace maorl
