// Checkpoint bytes: plain values and device arrays appended to / read from a
// byte vector in host order.  A short read is SOAK_ERROR_INVALID_ARGUMENT
// ("checkpoint: truncated").
#pragma once

#include "core/buffer.hpp"
#include "core/error.hpp"

#include <cstdint>
#include <cstring>
#include <vector>

namespace soak::bytes {

inline void put_raw(std::vector<uint8_t>& out, const void* data, size_t n) {
  const uint8_t* p = static_cast<const uint8_t*>(data);
  out.insert(out.end(), p, p + n);
}
inline void take_raw(const uint8_t*& p, const uint8_t* end, void* data, size_t n) {
  if (size_t(end - p) < n) fail(SOAK_ERROR_INVALID_ARGUMENT, "checkpoint: truncated");
  std::memcpy(data, p, n);
  p += n;
}
template <class T>
void put(std::vector<uint8_t>& out, const T& v) {
  put_raw(out, &v, sizeof(T));
}
template <class T>
void take(const uint8_t*& p, const uint8_t* end, T& v) {
  take_raw(p, end, &v, sizeof(T));
}
// The first n elements of a device buffer.
template <class T>
void put_buffer(std::vector<uint8_t>& out, const Buffer<T>& b, size_t n) {
  std::vector<T> h = b.to_vector(n);
  put_raw(out, h.data(), n * sizeof(T));
}
template <class T>
void take_buffer(const uint8_t*& p, const uint8_t* end, Buffer<T>& b, size_t n) {
  std::vector<T> h(n);
  take_raw(p, end, h.data(), n * sizeof(T));
  b.write(h.data(), n);
}

}  // namespace soak::bytes
