// Internal error type: every failure inside the library is a soak::Error that
// carries a soak_status; lib/api turns it into the returned status and message.
#pragma once

#include <soak/soak.h>

#include <stdexcept>
#include <string>

namespace soak {

class Error : public std::runtime_error {
 public:
  Error(soak_status status, const std::string& message)
      : std::runtime_error(message), status_(status) {}
  soak_status status() const { return status_; }

 private:
  soak_status status_;
};

[[noreturn]] inline void fail(soak_status status, const std::string& message) {
  throw Error(status, message);
}

// A step that went beyond what one of its checks covers (the no-leak reach,
// a tunnelling bound, a blow-up, a capped density solve): the pipeline may
// redo it from its saved start with a smaller dt.  `check` names the check.
class StepTooLarge : public Error {
 public:
  StepTooLarge(std::string check, const std::string& message)
      : Error(SOAK_ERROR_NUMERICAL, message), check_(std::move(check)) {}
  const std::string& check() const { return check_; }

 private:
  std::string check_;
};

[[noreturn]] inline void fail_step(const std::string& check, const std::string& message) {
  throw StepTooLarge(check, message);
}

// "CL_INVALID_VALUE" for -30, "CL_ERROR_<n>" for codes it does not know.
const char* cl_error_name(int code);

// The soak_status an OpenCL error code maps to (allocation failures are
// out-of-memory, build failures kernel-build, the rest SOAK_ERROR_OPENCL).
soak_status status_from_cl(int code);

}  // namespace soak
