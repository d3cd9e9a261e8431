#include "fixture.hpp"

namespace soak_test {
namespace {

std::unique_ptr<soak::Context>& context_slot() {
  static std::unique_ptr<soak::Context> ctx;
  return ctx;
}

// Releases the shared context before main returns, while the OpenCL
// implementation is still alive (oclgrind's runtime is gone by static
// destruction time).
class ReleaseContext : public ::testing::Environment {
 public:
  void TearDown() override { context_slot().reset(); }
};

const bool registered = (::testing::AddGlobalTestEnvironment(new ReleaseContext), true);

}  // namespace

LogCapture& shared_log() {
  static LogCapture log;
  return log;
}

soak::Context& shared_context() {
  if (!context_slot()) context_slot() = std::make_unique<soak::Context>(test_options());
  return *context_slot();
}

}  // namespace soak_test
