// The checkpoint format (3): magic, format version, total size, the scene's
// fingerprint, then sections (core/bytes.hpp: tag, version, length, payload,
// payload CRC-64), then a CRC-64 (XZ) over everything before it.  The
// pipeline's own section (PIPE) and the ledger's (LEDG) come first, then each
// stage's with state (core/stage.hpp), in plan order.
#pragma once

#include "pipeline/scene.hpp"
#include "stages/cloth.hpp"

#include <cstdint>
#include <vector>

namespace soak {

// A 64-bit FNV-1a fingerprint of everything that shapes the state, so a
// checkpoint is only loaded into the scene it was made from.
uint64_t fingerprint(const SceneSpec& s);

namespace checkpoint {

// The header; finish() fills in the total size and appends the checksum.
std::vector<uint8_t> begin(uint64_t fingerprint);
void finish(std::vector<uint8_t>& out);
// Checks the header, the size and the whole blob's checksum, then the
// fingerprint (SOAK_ERROR_INVALID_ARGUMENT / VERSION_MISMATCH, by name).
// Returns the sections' end; p points at the first.
const uint8_t* open(const uint8_t* data, size_t size, uint64_t fingerprint, const uint8_t*& p);

}  // namespace checkpoint
}  // namespace soak
