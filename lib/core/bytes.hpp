// Checkpoint bytes: plain values and device arrays appended to / read from a
// byte vector in host order.  A short read is SOAK_ERROR_INVALID_ARGUMENT
// ("checkpoint: truncated").  A checkpoint is sections (tag, version, length,
// payload, CRC-64 of the payload), so each stage can own and version its part.
#pragma once

#include "core/buffer.hpp"
#include "core/error.hpp"

#include <cstdint>
#include <array>
#include <cmath>
#include <cstring>
#include <string>
#include <vector>

namespace soak::bytes {

inline void put_raw(std::vector<uint8_t>& out, const void* data, size_t n) {
  const uint8_t* p = static_cast<const uint8_t*>(data);
  out.insert(out.end(), p, p + n);
}
inline void take_raw(const uint8_t*& p, const uint8_t* end, void* data, size_t n) {
  if (size_t(end - p) < n) fail(SOAK_ERROR_INVALID_ARGUMENT, "checkpoint: truncated");
  if (n) std::memcpy(data, p, n);  // an empty vector's data() may be null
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
std::vector<T> take_vector(const uint8_t*& p, const uint8_t* end, size_t n) {
  if (size_t(end - p) / sizeof(T) < n) fail(SOAK_ERROR_INVALID_ARGUMENT, "checkpoint: truncated");
  std::vector<T> h(n);
  take_raw(p, end, h.data(), n * sizeof(T));
  return h;
}
template <class T>
void take_buffer(const uint8_t*& p, const uint8_t* end, Buffer<T>& b, size_t n) {
  b.write(take_vector<T>(p, end, n));
}

// A loaded value that cannot be: SOAK_ERROR_INVALID_ARGUMENT naming it.
inline void check_value(bool ok, const char* what) {
  if (!ok) fail(SOAK_ERROR_INVALID_ARGUMENT, std::string("checkpoint: invalid ") + what);
}
inline bool finite(double v) { return std::isfinite(v); }

// CRC-64/XZ: detects every error burst up to 64 bits (any damaged byte).
inline uint64_t crc64(const uint8_t* p, size_t n, uint64_t crc = 0) {
  static const auto table = [] {
    std::array<uint64_t, 256> t{};
    for (uint64_t i = 0; i < 256; ++i) {
      uint64_t c = i;
      for (int k = 0; k < 8; ++k) c = c & 1 ? (c >> 1) ^ 0xC96C5795D7870F42ull : c >> 1;
      t[i] = c;
    }
    return t;
  }();
  crc = ~crc;
  for (size_t i = 0; i < n; ++i) crc = table[(crc ^ p[i]) & 0xff] ^ (crc >> 8);
  return ~crc;
}

constexpr uint32_t tag(const char (&s)[5]) {
  return uint32_t(uint8_t(s[0])) | uint32_t(uint8_t(s[1])) << 8 | uint32_t(uint8_t(s[2])) << 16 |
         uint32_t(uint8_t(s[3])) << 24;
}
// Writes a section header; end_section fills in the length and the checksum.
inline size_t begin_section(std::vector<uint8_t>& out, uint32_t tag_, uint32_t version) {
  put(out, tag_);
  put(out, version);
  put(out, uint64_t(0));
  return out.size();
}
inline void end_section(std::vector<uint8_t>& out, size_t payload) {
  const uint64_t len = out.size() - payload;
  std::memcpy(out.data() + payload - sizeof len, &len, sizeof len);
  put(out, crc64(out.data() + payload, len));
}
// Checks a section's tag, version and checksum; returns its payload's end
// (p then points at the payload).  close_section skips the checksum after it.
inline const uint8_t* open_section(const uint8_t*& p, const uint8_t* end, uint32_t tag_, uint32_t version,
                                   const char* what) {
  uint32_t t = 0, v = 0;
  uint64_t len = 0, crc = 0;
  take(p, end, t);
  take(p, end, v);
  take(p, end, len);
  const std::string name = std::string("checkpoint: section ") + what;
  if (t != tag_) fail(SOAK_ERROR_INVALID_ARGUMENT, name + " is missing");
  if (v != version)
    fail(SOAK_ERROR_VERSION_MISMATCH, name + " has format " + std::to_string(v) + ", this library reads " +
                                          std::to_string(version));
  if (len > size_t(end - p) || size_t(end - p) - len < sizeof crc) fail(SOAK_ERROR_INVALID_ARGUMENT, "checkpoint: truncated");
  std::memcpy(&crc, p + len, sizeof crc);
  if (crc != crc64(p, len)) fail(SOAK_ERROR_INVALID_ARGUMENT, name + " is damaged (checksum mismatch)");
  return p + len;
}
inline void close_section(const uint8_t*& p, const uint8_t* payload_end, const char* what) {
  if (p != payload_end) fail(SOAK_ERROR_INVALID_ARGUMENT, std::string("checkpoint: section ") + what + " has other lengths");
  p += sizeof(uint64_t);
}

}  // namespace soak::bytes
