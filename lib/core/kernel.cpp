#include "core/kernel.hpp"

#include "core/error.hpp"

namespace soak {

Kernel::Kernel(Context& ctx, const std::string& program, const char* name, size_t preferred_local)
    : ctx_(&ctx), name_(name) {
  try {
    kernel_ = cl::Kernel(ctx.program(program), name);
  } catch (const cl::Error& e) {
    fail(status_from_cl(e.err()), "kernel '" + name_ + "' of " + program + ".cl: " + cl_error_name(e.err()));
  }
  const cl::Device& dev = ctx.cl_device();
  size_t kmax = kernel_.getWorkGroupInfo<CL_KERNEL_WORK_GROUP_SIZE>(dev);
  size_t mult = kernel_.getWorkGroupInfo<CL_KERNEL_PREFERRED_WORK_GROUP_SIZE_MULTIPLE>(dev);
  size_t l = std::min(preferred_local, kmax);
  if (mult > 1 && l >= mult) l -= l % mult;
  local_ = std::max<size_t>(l, 1);
}

void Kernel::enqueue(size_t global) {
  try {
    ctx_->queue().enqueueNDRangeKernel(kernel_, cl::NullRange, cl::NDRange(global), cl::NDRange(local_));
  } catch (const cl::Error& e) {
    fail(status_from_cl(e.err()), "launching kernel '" + name_ + "' (" + std::to_string(global) + " items, local " +
                                      std::to_string(local_) + "): " + cl_error_name(e.err()));
  }
}

void Kernel::run(size_t items) {
  if (items == 0) return;
  enqueue((items + local_ - 1) / local_ * local_);
}

void Kernel::run_one_group() { enqueue(local_); }

}  // namespace soak
