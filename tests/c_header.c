/* The public header compiles as C99 (-std=c99 -pedantic -Wall -Werror) and a
 * C program can use the library: create a context, read its device, destroy it. */
#include <soak/soak.h>

#include <stdio.h>

int main(void) {
  soak_context_desc desc;
  soak_context* ctx = NULL;
  soak_device_info info;
  soak_status s;
  soak_context_desc_init(&desc);
  if (soak_version_number() != SOAK_VERSION_NUMBER) {
    fprintf(stderr, "version %u != %u\n", (unsigned)soak_version_number(), (unsigned)SOAK_VERSION_NUMBER);
    return 1;
  }
  s = soak_context_create(&desc, &ctx);
  if (s != SOAK_OK) {
    fprintf(stderr, "%s: %s\n", soak_status_name(s), soak_context_last_error(ctx));
    soak_context_destroy(ctx);
    return 1;
  }
  soak_device_info_init(&info);
  s = soak_context_device(ctx, &info);
  soak_context_destroy(ctx);
  if (s != SOAK_OK) return 1;
  printf("C API ok on %s\n", info.name);
  return 0;
}
