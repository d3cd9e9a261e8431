// Program building: every embedded source builds on the device, a broken
// source reports its build log, and the binary cache is used when valid and
// rebuilt when stale or corrupt.
#include "api/guard.hpp"
#include "core/error.hpp"
#include "core/kernel.hpp"
#include "core/kernel_sources.hpp"
#include "fixture.hpp"

#include <cstring>
#include <filesystem>
#include <fstream>

using namespace soak;
namespace fs = std::filesystem;

namespace {

class ProgramTest : public soak_test::SoakTest {};

fs::path fresh_dir(const std::string& name) {
  fs::path p = fs::temp_directory_path() / ("soak-test-" + name + "-" + std::to_string(::getpid()));
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

std::vector<fs::path> entries(const fs::path& dir) {
  std::vector<fs::path> out;
  for (auto& e : fs::directory_iterator(dir))
    if (e.path().extension() == ".bin") out.push_back(e.path());
  return out;
}

}  // namespace

TEST_F(ProgramTest, EveryEmbeddedKernelSourceBuilds) {
  ASSERT_GE(kEmbeddedKernelCount, 3u);
  for (size_t i = 0; i < kEmbeddedKernelCount; ++i) {
    SCOPED_TRACE(kEmbeddedKernels[i].name);
    std::string src(kEmbeddedKernels[i].text, kEmbeddedKernels[i].size);
    EXPECT_EQ(src.find("#include"), std::string::npos) << "include not resolved at build time";
    cl::Program p = ctx().build_source(kEmbeddedKernels[i].name, src, "-cl-std=CL1.2 -Werror");
    std::vector<cl::Kernel> kernels;
    p.createKernels(&kernels);
    EXPECT_GT(kernels.size(), 0u);
  }
}

TEST_F(ProgramTest, BrokenSourceGivesKernelBuildErrorWithTheLog) {
  const std::string src = "__kernel void broken(__global float* x) { x[0] = undefined_symbol + 1.0f; }\n";
  try {
    ctx().build_source("broken.cl", src, "-cl-std=CL1.2");
    FAIL() << "a broken kernel built";
  } catch (const Error& e) {
    EXPECT_EQ(e.status(), SOAK_ERROR_KERNEL_BUILD);
    std::string msg = e.what();
    EXPECT_NE(msg.find("broken.cl"), std::string::npos) << msg;
    EXPECT_NE(msg.find("undefined_symbol"), std::string::npos) << "the build log is missing: " << msg;
  }
}

TEST_F(ProgramTest, UnknownProgramIsAnInternalError) {
  try {
    ctx().program("no_such_program");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.status(), SOAK_ERROR_INTERNAL);
  }
}

TEST_F(ProgramTest, BinaryCacheIsReusedAndStaleOrCorruptEntriesAreRebuilt) {
  soak_test::ExpectErrors expected;  // the rejected entries are warned about
  fs::path dir = fresh_dir("cache");
  ContextOptions o = soak_test::test_options();
  o.cache_dir_given = true;
  o.cache_dir = dir.string();
  auto run_scan = [](Context& c) {  // exercises a program loaded either way
    Kernel k(c, "radix_sort", "radix_iota");
    Buffer<cl_uint> v(c, 300, "test.iota");
    k.args(cl_uint(300), v).run(300);
    std::vector<cl_uint> got = v.to_vector(300);
    for (cl_uint i = 0; i < 300; ++i) ASSERT_EQ(got[i], i);
  };
  {
    Context c(o);
    run_scan(c);
    EXPECT_EQ(c.programs_built(), 1u);
    EXPECT_EQ(c.programs_from_cache(), 0u);
  }
  ASSERT_EQ(entries(dir).size(), 1u);
  {
    Context c(o);
    run_scan(c);
    EXPECT_EQ(c.programs_built(), 0u);
    EXPECT_EQ(c.programs_from_cache(), 1u);
    EXPECT_EQ(c.cache_rejected(), 0u);
  }
  // Corrupt the payload: the checksum catches it; rebuilt, rewritten, warned.
  fs::path entry = entries(dir).at(0);
  {
    std::fstream f(entry, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(-16, std::ios::end);
    f.write("garbage-garbage!", 16);
  }
  {
    Context c(o);
    run_scan(c);
    EXPECT_EQ(c.cache_rejected(), 1u);
    EXPECT_EQ(c.programs_built(), 1u);
  }
  ASSERT_FALSE(soak_test::shared_log().warnings.empty());
  EXPECT_NE(soak_test::shared_log().warnings.back().find("checksum"), std::string::npos);
  {
    Context c(o);
    run_scan(c);
    EXPECT_EQ(c.programs_from_cache(), 1u) << "the rebuilt entry was not rewritten";
  }
  // A stale entry (another key under the same name) and a truncated one are rebuilt.
  {
    std::ofstream f(entry, std::ios::binary | std::ios::trunc);
    f.write("SOAKBIN1", 8);
    uint64_t klen = 5;
    f.write(reinterpret_cast<const char*>(&klen), 8);
    f.write("other", 5);
  }
  {
    Context c(o);
    run_scan(c);
    EXPECT_EQ(c.cache_rejected(), 1u);
  }
  fs::resize_file(entry, 12);
  {
    Context c(o);
    run_scan(c);
    EXPECT_EQ(c.cache_rejected(), 1u);
  }
  // A header claiming a 1 GiB payload in a small file is rejected before any allocation.
  {
    std::string good;
    {
      std::ifstream f(entry, std::ios::binary);
      good.assign(std::istreambuf_iterator<char>(f), {});
    }
    uint64_t klen;
    std::memcpy(&klen, good.data() + 8, 8);
    uint64_t huge = 1ull << 30;
    std::memcpy(&good[16 + klen], &huge, 8);
    std::ofstream(entry, std::ios::binary | std::ios::trunc) << good;
  }
  {
    Context c(o);
    run_scan(c);
    EXPECT_EQ(c.cache_rejected(), 1u);
    EXPECT_NE(soak_test::shared_log().warnings.back().find("size does not match"), std::string::npos)
        << soak_test::shared_log().warnings.back();
  }
  fs::remove_all(dir);
}

TEST_F(ProgramTest, UnwritableCacheDirectoryOnlyWarns) {
  soak_test::ExpectErrors expected;
  fs::path dir = fresh_dir("nocache");
  fs::path file = dir / "a-file";
  std::ofstream(file) << "x";
  ContextOptions o = soak_test::test_options();
  o.cache_dir_given = true;
  o.cache_dir = (file / "sub").string();  // a directory below a regular file cannot exist
  Context c(o);
  EXPECT_TRUE(c.cache_dir().empty());
  ASSERT_FALSE(soak_test::shared_log().warnings.empty());
  EXPECT_NE(soak_test::shared_log().warnings.back().find("program cache disabled"), std::string::npos);
  Kernel k(c, "scan", "scan_chunk_sums");
  EXPECT_GT(k.local(), 0u);
  fs::remove_all(dir);
}

TEST_F(ProgramTest, LocalSizeComesFromTheKernelAndDevice) {
  Kernel k(ctx(), "scan", "scan_partials", 256);
  size_t kmax = cl::Kernel(ctx().program("scan"), "scan_partials")
                    .getWorkGroupInfo<CL_KERNEL_WORK_GROUP_SIZE>(ctx().cl_device());
  EXPECT_LE(k.local(), std::min<size_t>(256, kmax));
  EXPECT_GE(k.local(), 1u);
}

TEST_F(ProgramTest, AllocationBeyondTheDeviceLimitIsAReadableError) {
  const uint64_t too_big = ctx().info().max_allocation_bytes / sizeof(cl_float4) + 1;
  try {
    Buffer<cl_float4> b(ctx(), size_t(too_big), "test.huge");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.status(), SOAK_ERROR_OUT_OF_DEVICE_MEMORY);
    EXPECT_NE(std::string(e.what()).find("test.huge"), std::string::npos) << e.what();
  }
  uint64_t before = ctx().device_bytes();
  {
    Buffer<cl_uint> b(ctx(), 1000, "test.small");
    EXPECT_EQ(ctx().device_bytes(), before + 4000);
  }
  EXPECT_EQ(ctx().device_bytes(), before);
}

TEST_F(ProgramTest, BuildFailureCrossesTheCApiAsStatusAndMessage) {
  // The path every entry point takes: an exception inside becomes the status,
  // the last error (with the build log) and an error in the log callback.
  soak_test::ExpectErrors expected;
  soak_context_desc desc;
  soak_context_desc_init(&desc);
  desc.log_callback = soak_test::capture_log;
  desc.log_user = &soak_test::shared_log();
  soak_context* c = nullptr;
  ASSERT_EQ(soak_context_create(&desc, &c), SOAK_OK) << soak_context_last_error(c);
  soak_status s = soak::api::guard(c, "soak_test_entry", [&] {
    c->impl->build_source("bad.cl", "__kernel void k(void) { int x = ; }", "-cl-std=CL1.2");
    return SOAK_OK;
  });
  EXPECT_EQ(s, SOAK_ERROR_KERNEL_BUILD);
  std::string msg = soak_context_last_error(c);
  EXPECT_EQ(msg.rfind("soak_test_entry: building 'bad.cl'", 0), 0u) << msg;
  EXPECT_NE(msg.find("build log"), std::string::npos) << msg;
  EXPECT_EQ(soak_context_last_status(c), SOAK_ERROR_KERNEL_BUILD);
  ASSERT_FALSE(soak_test::shared_log().errors.empty());
  EXPECT_EQ(soak_test::shared_log().errors.back(), msg);
  // a cl::Error and a std::exception are converted too
  EXPECT_EQ(soak::api::guard(c, "f", []() -> soak_status { throw cl::Error(CL_INVALID_KERNEL_ARGS, "clEnqueueNDRangeKernel"); }),
            SOAK_ERROR_OPENCL);
  EXPECT_NE(std::string(soak_context_last_error(c)).find("CL_INVALID_KERNEL_ARGS"), std::string::npos);
  EXPECT_EQ(soak::api::guard(c, "f", []() -> soak_status { throw std::runtime_error("boom"); }), SOAK_ERROR_INTERNAL);
  EXPECT_EQ(soak::api::guard(c, "f", []() -> soak_status { throw std::bad_alloc(); }), SOAK_ERROR_OUT_OF_HOST_MEMORY);
  soak_context_destroy(c);
}
