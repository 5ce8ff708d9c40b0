#pragma once
// The messages between rank 0 and the other ranks (distributed.hpp), internal to src/dist. Batch
// messages are arrays of doubles: a header, then column-major blocks. Counts up to 2⁵³ are exact
// in a double.
#include <cstddef>
#include <cstring>
#include <type_traits>
#include <vector>

namespace kessel::dist::message {

enum Tag : int {
  kSetup = 101,       // rank 0 → rank: the likelihood's description (text)
  kSetupReply = 102,  // rank → 0: JSON {"ok", "threads", "cores", "node", "error"}
  kBatch = 103,       // rank 0 → rank: a chunk of columns to evaluate
  kResult = 104,      // rank → 0: their ℓ and payloads
  kTeardown = 105,    // rank 0 → rank: drop the likelihood
  kEnd = 106,         // rank 0 → rank: return this exit code (one int32)
};

// kBatch: header, then θ (d × cols), then the handoff (handoff_rows × cols).
struct BatchHeader {
  double kind = 0;  // 0: the likelihood ℓ, 1: its surrogate ℓ̃
  double stage = 0, move = -1;
  double d = 0, cols = 0, handoff_rows = 0, payload_rows = 0;
  double first = 0;  // the chunk's first column in rank 0's batch
};

// kResult: header, then ℓ (cols), then the payloads (payload_rows × cols).
struct ResultHeader {
  double first = 0, cols = 0, payload_rows = 0;
  double stop_signal = 0;   // the rank's pending stop signal, or 0
  double busy_seconds = 0;  // wall time of this chunk's evaluation
};

template <class Header>
constexpr std::size_t header_doubles() {
  static_assert(sizeof(Header) % sizeof(double) == 0);
  return sizeof(Header) / sizeof(double);
}

template <class Header>
void put_header(std::vector<double>& buffer, const Header& h) {
  std::memcpy(buffer.data(), &h, sizeof h);
}

template <class Header>
Header get_header(const double* buffer) {
  Header h;
  static_assert(std::is_trivially_copyable_v<Header>);
  std::memcpy(static_cast<void*>(&h), buffer, sizeof h);
  return h;
}

}  // namespace kessel::dist::message
