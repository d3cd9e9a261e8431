// The C ABI, through the public header only: versions, statuses, devices,
// context creation and its failures, NULL handles, struct sizes, logging.
#include <soak/soak.h>

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <random>
#include <string>
#include <vector>

namespace {

struct Log {
  std::vector<std::string> errors;
  std::vector<soak_log_level> levels;
  bool expect_errors = false;
};

void on_log(void* user, soak_log_level level, const char* msg) {
  Log* log = static_cast<Log*>(user);
  log->levels.push_back(level);
  if (level == SOAK_LOG_ERROR) log->errors.push_back(msg);
}

class ApiTest : public ::testing::Test {
 protected:
  void TearDown() override {
    for (soak_context* c : contexts_) soak_context_destroy(c);
    if (!log_.expect_errors)
      for (const auto& e : log_.errors) ADD_FAILURE() << "the library logged an error: " << e;
  }
  soak_context_desc desc() {
    soak_context_desc d;
    soak_context_desc_init(&d);
    d.log_callback = on_log;
    d.log_user = &log_;
    d.log_level = SOAK_LOG_DEBUG;
    return d;
  }
  soak_status create(const soak_context_desc& d, soak_context** out) {
    soak_status s = soak_context_create(&d, out);
    if (*out) contexts_.push_back(*out);
    return s;
  }
  soak_context* good() {
    soak_context* c = nullptr;
    soak_context_desc d = desc();
    EXPECT_EQ(create(d, &c), SOAK_OK) << soak_context_last_error(c);
    return c;
  }
  Log log_;
  std::vector<soak_context*> contexts_;
};

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

}  // namespace

TEST_F(ApiTest, VersionOfLibraryMatchesHeader) {
  EXPECT_EQ(soak_version_number(), uint32_t(SOAK_VERSION_NUMBER));
  std::string v = std::to_string(SOAK_VERSION_MAJOR) + "." + std::to_string(SOAK_VERSION_MINOR) + "." +
                  std::to_string(SOAK_VERSION_PATCH);
  EXPECT_EQ(v, soak_version_string());
}

TEST_F(ApiTest, StatusNamesAreStableAndSigned) {
  EXPECT_STREQ(soak_status_name(SOAK_OK), "SOAK_OK");
  EXPECT_STREQ(soak_status_name(SOAK_NOT_CONVERGED), "SOAK_NOT_CONVERGED");
  EXPECT_STREQ(soak_status_name(SOAK_ERROR_NO_DEVICE), "SOAK_ERROR_NO_DEVICE");
  EXPECT_STREQ(soak_status_name(SOAK_ERROR_VERSION_MISMATCH), "SOAK_ERROR_VERSION_MISMATCH");
  EXPECT_STREQ(soak_status_name(12345), "SOAK_UNKNOWN_STATUS");
  EXPECT_GT(SOAK_NOT_CONVERGED, 0);
  for (soak_status s = -12; s <= -1; ++s) EXPECT_TRUE(contains(soak_status_name(s), "SOAK_ERROR_")) << s;
}

TEST_F(ApiTest, DevicesAreListedWithTheirProperties) {
  uint32_t count = 0;
  char err[256];
  ASSERT_GE(soak_devices_list(nullptr, 0, &count, err, sizeof err), 0) << err;
  ASSERT_GT(count, 0u) << "the suite needs an OpenCL device";
  std::vector<soak_device_info> infos(count);
  for (auto& i : infos) soak_device_info_init(&i);
  ASSERT_EQ(soak_devices_list(infos.data(), count, &count, err, sizeof err), SOAK_OK) << err;
  for (uint32_t i = 0; i < count; ++i) {
    EXPECT_EQ(infos[i].index, i);
    EXPECT_GT(std::string(infos[i].name).size(), 0u);
    EXPECT_GT(infos[i].compute_units, 0u);
    EXPECT_GT(infos[i].global_memory_bytes, 0u);
    EXPECT_TRUE(contains(infos[i].opencl_version, "OpenCL")) << infos[i].opencl_version;
  }
  if (count > 1) {  // truncation is a warning, not an error
    uint32_t n = 0;
    EXPECT_EQ(soak_devices_list(infos.data(), 1, &n, err, sizeof err), SOAK_TRUNCATED);
    EXPECT_EQ(n, count);
  }
  EXPECT_EQ(soak_devices_list(nullptr, 0, nullptr, err, sizeof err), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(err, "count"));
  EXPECT_EQ(soak_devices_list(nullptr, 3, &count, nullptr, 0), SOAK_ERROR_INVALID_ARGUMENT);
}

TEST_F(ApiTest, ContextOnTheDefaultDeviceReportsItsDevice) {
  soak_context* c = good();
  soak_device_info info;
  soak_device_info_init(&info);
  ASSERT_EQ(soak_context_device(c, &info), SOAK_OK);
  EXPECT_GT(std::string(info.name).size(), 0u);
  EXPECT_STREQ(soak_context_last_error(c), "");
  soak_context_stats st;
  soak_context_stats_init(&st);
  ASSERT_EQ(soak_context_get_stats(c, &st), SOAK_OK);
}

TEST_F(ApiTest, DeviceChosenByIndexTypeAndName) {
  soak_context* c = good();
  soak_device_info info;
  soak_device_info_init(&info);
  ASSERT_EQ(soak_context_device(c, &info), SOAK_OK);
  std::string idx = std::to_string(info.index), name = info.name;
  std::string type = info.type == SOAK_DEVICE_TYPE_GPU ? "gpu" : info.type == SOAK_DEVICE_TYPE_CPU ? "cpu" : "";
  std::vector<std::string> selectors = {idx, name.substr(0, 6)};
  if (!type.empty()) selectors.push_back(type);
  for (const std::string& sel : selectors) {
    soak_context_desc d = desc();
    d.device = sel.c_str();
    soak_context* c2 = nullptr;
    ASSERT_EQ(create(d, &c2), SOAK_OK) << sel << ": " << soak_context_last_error(c2);
    soak_device_info i2;
    soak_device_info_init(&i2);
    soak_context_device(c2, &i2);
    EXPECT_EQ(i2.platform_index, info.platform_index) << sel;
  }
}

TEST_F(ApiTest, BadDeviceStringListsTheAvailableDevices) {
  log_.expect_errors = true;
  for (const char* sel : {"no-such-device-xyz", "987", "gpu:99", "cpu:x"}) {
    soak_context_desc d = desc();
    d.device = sel;
    soak_context* c = nullptr;
    EXPECT_EQ(create(d, &c), SOAK_ERROR_NO_DEVICE) << sel;
    ASSERT_NE(c, nullptr) << "a failed create still returns a handle for the message";
    std::string msg = soak_context_last_error(c);
    EXPECT_TRUE(contains(msg, "soak_context_create")) << msg;
    EXPECT_TRUE(contains(msg, sel)) << msg;
    EXPECT_TRUE(contains(msg, "[0]")) << "the message should list the devices: " << msg;
    // every other call on a failed context says so
    soak_device_info info;
    soak_device_info_init(&info);
    EXPECT_EQ(soak_context_device(c, &info), SOAK_ERROR_CONTEXT_FAILED);
    EXPECT_TRUE(contains(soak_context_last_error(c), "no-such-device-xyz") || contains(soak_context_last_error(c), sel));
  }
  EXPECT_FALSE(log_.errors.empty()) << "errors reach the log callback";
}

TEST_F(ApiTest, SoakDeviceEnvironmentVariableIsUsedWhenNoDeviceIsGiven) {
  log_.expect_errors = true;
  const char* old = std::getenv("SOAK_DEVICE");
  std::string saved = old ? old : "";
  setenv("SOAK_DEVICE", "no-such-device-env", 1);
  soak_context* c = nullptr;
  EXPECT_EQ(create(desc(), &c), SOAK_ERROR_NO_DEVICE);
  EXPECT_TRUE(contains(soak_context_last_error(c), "SOAK_DEVICE")) << soak_context_last_error(c);
  // an explicit device wins over the variable
  soak_context_desc d = desc();
  d.device = "0";
  soak_context* c2 = nullptr;
  EXPECT_EQ(create(d, &c2), SOAK_OK);
  if (old)
    setenv("SOAK_DEVICE", saved.c_str(), 1);
  else
    unsetenv("SOAK_DEVICE");
}

TEST_F(ApiTest, VersionMismatchIsDetectedAtCreation) {
  log_.expect_errors = true;
  soak_context_desc d = desc();
  d.header_version = SOAK_VERSION_NUMBER + 10000;  // a header of the next major version
  soak_context* c = nullptr;
  EXPECT_EQ(create(d, &c), SOAK_ERROR_VERSION_MISMATCH);
  std::string msg = soak_context_last_error(c);
  EXPECT_TRUE(contains(msg, soak_version_string())) << msg;
  EXPECT_TRUE(contains(msg, "1." + std::to_string(SOAK_VERSION_MINOR))) << msg;
}

TEST_F(ApiTest, OtherMinorVersionsAndGarbageDescriptorsAreRefused) {
  log_.expect_errors = true;
  for (int delta : {-100, 100, 1 - SOAK_VERSION_NUMBER}) {  // 0.(minor-1), 0.(minor+1), 0.0.1
    soak_context_desc d = desc();
    d.header_version = uint32_t(int(SOAK_VERSION_NUMBER) + delta);
    soak_context* c = nullptr;
    EXPECT_EQ(create(d, &c), SOAK_ERROR_VERSION_MISMATCH) << d.header_version;
  }
  // a caller that forgot _init(): nothing in it is used, the callback included
  soak_context_desc garbage;
  std::memset(&garbage, 0xAB, sizeof garbage);
  soak_context* c = nullptr;
  EXPECT_EQ(soak_context_create(&garbage, &c), SOAK_ERROR_VERSION_MISMATCH);
  ASSERT_NE(c, nullptr);
  EXPECT_TRUE(contains(soak_context_last_error(c), "rebuild against")) << soak_context_last_error(c);
  soak_context_destroy(c);
}

TEST_F(ApiTest, BadStructSizeAndNullArgumentsAreRejected) {
  log_.expect_errors = true;
  EXPECT_EQ(soak_context_create(nullptr, nullptr), SOAK_ERROR_INVALID_ARGUMENT);
  soak_context* c = nullptr;
  EXPECT_EQ(soak_context_create(nullptr, &c), SOAK_ERROR_INVALID_ARGUMENT);
  ASSERT_NE(c, nullptr);
  EXPECT_TRUE(contains(soak_context_last_error(c), "desc is NULL"));
  soak_context_destroy(c);
  soak_context_desc d = desc();
  d.struct_size = 12;
  c = nullptr;
  EXPECT_EQ(create(d, &c), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(soak_context_last_error(c), "struct_size")) << soak_context_last_error(c);

  // NULL handles: a status, never a crash
  soak_device_info info;
  soak_device_info_init(&info);
  EXPECT_EQ(soak_context_device(nullptr, &info), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_EQ(soak_context_get_stats(nullptr, nullptr), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_EQ(soak_bench_neighbors(nullptr, nullptr, nullptr), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(soak_context_last_error(nullptr), "NULL"));
  EXPECT_EQ(soak_context_last_status(nullptr), SOAK_ERROR_INVALID_ARGUMENT);
  soak_context_destroy(nullptr);

  soak_context* g = good();
  EXPECT_EQ(soak_context_device(g, nullptr), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(soak_context_last_error(g), "soak_context_device: info is NULL")) << soak_context_last_error(g);
  EXPECT_EQ(soak_context_last_status(g), SOAK_ERROR_INVALID_ARGUMENT);
  info.struct_size = 4;
  EXPECT_EQ(soak_context_device(g, &info), SOAK_ERROR_INVALID_ARGUMENT);
  // a success clears the last error
  soak_device_info_init(&info);
  EXPECT_EQ(soak_context_device(g, &info), SOAK_OK);
  EXPECT_STREQ(soak_context_last_error(g), "");
}

TEST_F(ApiTest, LogCallbackGetsTheUserPointerAndRespectsTheLevel) {
  log_.expect_errors = true;
  Log quiet;
  soak_context_desc d = desc();
  d.log_user = &quiet;
  d.log_level = SOAK_LOG_ERROR;
  soak_context* c = nullptr;
  ASSERT_EQ(create(d, &c), SOAK_OK);
  for (soak_log_level l : quiet.levels) EXPECT_EQ(l, SOAK_LOG_ERROR);
  EXPECT_EQ(soak_context_device(c, nullptr), SOAK_ERROR_INVALID_ARGUMENT);
  ASSERT_EQ(quiet.errors.size(), 1u);
  EXPECT_TRUE(contains(quiet.errors[0], "info is NULL"));
}

TEST_F(ApiTest, BenchNeighborsValidatesInputAndComputesTheDensity) {
  soak_context* c = good();
  const uint32_t n = 2000;
  std::mt19937 rng(2);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::vector<float> pos(3 * n), dens(n);
  for (float& x : pos) x = u(rng);
  soak_neighbor_bench_desc b;
  soak_neighbor_bench_desc_init(&b);
  b.count = n;
  b.positions = pos.data();
  b.support_radius = 0.15f;
  b.mass = 2.0f;
  b.domain_max[0] = b.domain_max[1] = b.domain_max[2] = 1.0f;
  b.repetitions = 1;
  b.density_out = dens.data();
  soak_neighbor_bench_result r;
  soak_neighbor_bench_result_init(&r);
  ASSERT_EQ(soak_bench_neighbors(c, &b, &r), SOAK_OK) << soak_context_last_error(c);
  EXPECT_GT(r.rebuild_s, 0.0);
  EXPECT_GT(r.neighbor_pairs, uint64_t(n));
  // density of particle 17, by brute force in double
  const double h = b.support_radius, sigma = 8.0 / (M_PI * h * h * h);
  double sum = 0;
  for (uint32_t j = 0; j < n; ++j) {
    double r2 = 0;
    for (int a = 0; a < 3; ++a) r2 += std::pow(double(pos[3 * 17 + a]) - pos[3 * j + a], 2);
    double q = std::sqrt(r2) / h;
    sum += 2.0 * sigma * (q <= 0.5 ? 6 * q * q * (q - 1) + 1 : q < 1 ? 2 * std::pow(1 - q, 3) : 0);
  }
  EXPECT_NEAR(dens[17], sum, 1e-5 * sum);

  log_.expect_errors = true;
  soak_neighbor_bench_desc bad = b;
  bad.positions = nullptr;
  EXPECT_EQ(soak_bench_neighbors(c, &bad, &r), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(soak_context_last_error(c), "positions")) << soak_context_last_error(c);
  bad = b;
  bad.support_radius = -1.0f;
  EXPECT_EQ(soak_bench_neighbors(c, &bad, &r), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(soak_context_last_error(c), "support radius")) << soak_context_last_error(c);
  bad = b;
  bad.domain_max[2] = -5.0f;
  EXPECT_EQ(soak_bench_neighbors(c, &bad, &r), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(soak_context_last_error(c), "domain z")) << soak_context_last_error(c);
  bad = b;
  bad.repetitions = 100000;
  EXPECT_EQ(soak_bench_neighbors(c, &bad, &r), SOAK_ERROR_INVALID_ARGUMENT);
  // nothing is written to caller memory by a call that fails
  std::vector<float> untouched(n, -7.0f);
  bad = b;
  bad.density_out = untouched.data();
  soak_neighbor_bench_result small_result;
  soak_neighbor_bench_result_init(&small_result);
  small_result.struct_size = 8;
  EXPECT_EQ(soak_bench_neighbors(c, &bad, &small_result), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_EQ(untouched[0], -7.0f);
  bad = b;
  bad.struct_size = sizeof(bad) + 8;
  EXPECT_EQ(soak_bench_neighbors(c, &bad, &r), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_EQ(soak_bench_neighbors(c, &b, nullptr), SOAK_ERROR_INVALID_ARGUMENT);
}
