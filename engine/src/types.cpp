#include "markerfill/engine/types.hpp"

namespace markerfill::engine {

const char* to_string(SampleState state) {
  switch (state) {
    case SampleState::observed:
      return "observed";
    case SampleState::filled:
      return "filled";
    case SampleState::coasted:
      return "coasted";
    case SampleState::unfillable:
      return "unfillable";
    case SampleState::missing:
      return "missing";
  }
  return "unknown";
}

}  // namespace markerfill::engine
