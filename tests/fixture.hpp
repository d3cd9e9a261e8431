// Test fixture shared by the suites: one soak::Context per process (programs
// build once), on the device SOAK_DEVICE names; any error the library logs
// fails the test unless the test declared it expects errors.
#pragma once

#include "core/context.hpp"

#include <gtest/gtest.h>

#include <memory>
#include <string>
#include <vector>

namespace soak_test {

struct LogCapture {
  std::vector<std::string> errors, warnings, all;
  int expected = 0;  // > 0 while an ExpectErrors scope is open
};

inline void capture_log(void* user, soak_log_level level, const char* message) {
  auto* log = static_cast<LogCapture*>(user);
  log->all.push_back(message);
  if (level == SOAK_LOG_ERROR) log->errors.push_back(message);
  if (level == SOAK_LOG_WARNING) log->warnings.push_back(message);
}

// The process-wide log and context (created on first use).
LogCapture& shared_log();
soak::Context& shared_context();

class SoakTest : public ::testing::Test {
 protected:
  void SetUp() override {
    shared_log() = LogCapture{};
    ctx_ = &shared_context();
  }
  void TearDown() override {
    LogCapture& log = shared_log();
    for (const std::string& e : log.errors) ADD_FAILURE() << "the library logged an error: " << e;
    for (const std::string& w : log.warnings) ADD_FAILURE() << "the library logged a warning: " << w;
  }
  soak::Context& ctx() { return *ctx_; }
  soak::Context* ctx_ = nullptr;
};

// Declares that the enclosed code is meant to make the library log errors or
// warnings; what it logged is dropped when the scope closes, anything logged
// outside such a scope fails the test.
struct ExpectErrors {
  ExpectErrors() { ++shared_log().expected; }
  ~ExpectErrors() {
    --shared_log().expected;
    shared_log().errors.clear();
    shared_log().warnings.clear();
  }
};

// Options for a context that reports into the shared log.
inline soak::ContextOptions test_options() {
  soak::ContextOptions o;
  o.log_callback = capture_log;
  o.log_user = &shared_log();
  o.log_level = SOAK_LOG_DEBUG;
  return o;
}

// True when the run is a small-input one (oclgrind): tests scale their sizes down.
inline bool small_inputs() {
  const char* s = std::getenv("SOAK_TEST_SMALL");
  return s && *s && std::string(s) != "0";
}

}  // namespace soak_test
