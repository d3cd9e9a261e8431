// Typed device buffer with memory accounting: the context checks the device's
// limits before every allocation, so running out is a readable error.
#pragma once

#include "core/context.hpp"
#include "core/error.hpp"

#include <algorithm>
#include <string>
#include <utility>
#include <vector>

namespace soak {

template <class T>
class Buffer {
 public:
  Buffer() = default;
  Buffer(Context& ctx, size_t count, const char* name) : ctx_(&ctx), name_(name) { allocate(count); }
  ~Buffer() { release(); }
  Buffer(Buffer&& o) noexcept { swap(o); }
  Buffer& operator=(Buffer&& o) noexcept {
    swap(o);
    return *this;
  }
  Buffer(const Buffer&) = delete;
  Buffer& operator=(const Buffer&) = delete;

  void swap(Buffer& o) noexcept {
    std::swap(ctx_, o.ctx_);
    std::swap(buf_, o.buf_);
    std::swap(count_, o.count_);
    std::swap(name_, o.name_);
  }

  size_t size() const { return count_; }
  const cl::Buffer& cl() const { return buf_; }
  const char* name() const { return name_; }

  // Grows to hold at least `count` elements; contents are lost when it grows.
  void ensure(size_t count) {
    if (count > count_) {
      release();
      allocate(std::max(count, count_ + count_ / 2));
    }
  }

  void write(const T* host, size_t n, size_t offset = 0) {
    if (n == 0) return;
    check_range(n, offset);
    ctx_->queue().enqueueWriteBuffer(buf_, CL_TRUE, offset * sizeof(T), n * sizeof(T), host);
  }
  void write(const std::vector<T>& v) { write(v.data(), v.size()); }
  void read(T* host, size_t n, size_t offset = 0) const {
    if (n == 0) return;
    check_range(n, offset);
    ctx_->queue().enqueueReadBuffer(buf_, CL_TRUE, offset * sizeof(T), n * sizeof(T), host);
  }
  std::vector<T> to_vector(size_t n) const {
    std::vector<T> v(n);
    read(v.data(), n);
    return v;
  }
  T read_one(size_t index) const {
    T v;
    read(&v, 1, index);
    return v;
  }
  void fill(const T& value, size_t n, size_t offset = 0) {
    if (n == 0) return;
    check_range(n, offset);
    ctx_->queue().enqueueFillBuffer(buf_, value, offset * sizeof(T), n * sizeof(T));
  }
  void copy_from(const Buffer& src, size_t n) {
    if (n == 0) return;
    check_range(n, 0);
    src.check_range(n, 0);
    ctx_->queue().enqueueCopyBuffer(src.buf_, buf_, 0, 0, n * sizeof(T));
  }

 private:
  void allocate(size_t count) {
    size_t n = std::max<size_t>(count, 1);  // OpenCL has no empty buffers
    ctx_->reserve_device_bytes(n * sizeof(T), name_);
    try {
      buf_ = cl::Buffer(ctx_->cl_context(), CL_MEM_READ_WRITE, n * sizeof(T));
    } catch (...) {
      ctx_->release_device_bytes(n * sizeof(T));
      throw;
    }
    count_ = n;
  }
  void release() {
    if (ctx_ && count_) ctx_->release_device_bytes(count_ * sizeof(T));
    buf_ = cl::Buffer();
    count_ = 0;
  }
  void check_range(size_t n, size_t offset) const {
    if (offset + n > count_)
      fail(SOAK_ERROR_INTERNAL, std::string("buffer '") + name_ + "': access of " + std::to_string(n) +
                                    " elements at " + std::to_string(offset) + " past its size " +
                                    std::to_string(count_));
  }

  Context* ctx_ = nullptr;
  cl::Buffer buf_;
  size_t count_ = 0;
  const char* name_ = "";
};

}  // namespace soak
