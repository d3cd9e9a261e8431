// A kernel with its launch geometry: the local size comes from the device's
// answer for this kernel (never assumed), the global size is padded to it.
#pragma once

#include "core/buffer.hpp"
#include "core/context.hpp"

#include <string>

namespace soak {

struct LocalMem {
  size_t bytes;
};

class Kernel {
 public:
  Kernel() = default;
  // `preferred_local` is an upper bound; the kernel's own limit and the
  // device's preferred multiple decide the final size.
  Kernel(Context& ctx, const std::string& program, const char* name, size_t preferred_local = 128);

  template <class... A>
  Kernel& args(const A&... a) {
    cl_uint i = 0;
    (set(i++, a), ...);
    return *this;
  }
  // Enqueues `items` work-items (rounded up to the local size); kernels guard
  // their own bounds.  A zero count enqueues nothing.
  void run(size_t items);
  // Exactly one work-group of local() items.
  void run_one_group();
  size_t local() const { return local_; }
  const char* name() const { return name_.c_str(); }

 private:
  template <class T>
  void set(cl_uint i, const Buffer<T>& b) {
    kernel_.setArg(i, b.cl());
  }
  void set(cl_uint i, const LocalMem& m) { kernel_.setArg(i, cl::Local(m.bytes)); }
  template <class T>
  void set(cl_uint i, const T& v) {
    kernel_.setArg(i, v);
  }
  void enqueue(size_t global);

  Context* ctx_ = nullptr;
  cl::Kernel kernel_;
  std::string name_;
  size_t local_ = 1;
};

}  // namespace soak
