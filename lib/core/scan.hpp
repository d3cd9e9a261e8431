// Exclusive prefix sum of uint arrays on the device (cl/scan.cl).
#pragma once

#include "core/buffer.hpp"
#include "core/kernel.hpp"

namespace soak {

class Scan {
 public:
  explicit Scan(Context& ctx);
  // out[i] = sum of in[0..i) for i < n; out may be the same buffer as in.
  // The sum of all n lands in total()[0] (on the device: read it only if needed).
  void exclusive(const Buffer<cl_uint>& in, Buffer<cl_uint>& out, size_t n);
  const Buffer<cl_uint>& total() const { return total_; }
  // Sum of in[0..n) in 64 bits, read back to the host (one small readback).
  uint64_t sum64(const Buffer<cl_uint>& in, size_t n);
  // Sum of in[0..n): float partial sums in a fixed order, added in double on
  // the host (one small readback), so the result is reproducible.
  double sum(const Buffer<cl_float>& in, size_t n);
  // Number of chunks (work-items) used for n elements on this device.
  size_t chunks_for(size_t n) const;

 private:
  // Per-chunk sums on the device, added on the host in chunk order.
  template <class In, class Acc, class Total>
  Total chunk_total(Kernel& k, const Buffer<In>& in, size_t n, Buffer<Acc>& partial);

  Context& ctx_;
  Kernel sums_, partials_, apply_, wide_, fsums_;
  Buffer<cl_uint> partial_, total_;
  Buffer<cl_ulong> wide_partial_;
  Buffer<cl_float> float_partial_;
  size_t max_chunks_;
};

}  // namespace soak
