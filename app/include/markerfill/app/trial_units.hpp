#pragma once

#include <string>

#include "markerfill/formats/result.hpp"
#include "markerfill/formats/trial.hpp"

namespace markerfill::app {

// The engine's defaults (σ_R, Q) are in millimetres. These convert a trial's positions to mm
// and back, keeping the file's own unit on output.
struct UnitScale {
  double mm_per_unit = 1.0;
  std::string units;     // as the file names them
  bool assumed = false;  // the file did not say; `units` came from --units or the mm default
};

// Fails for a unit we do not know (never guesses silently).
formats::Result<UnitScale> unit_scale(const formats::Trial& trial, const std::string& path);
// The same for positions in `units` ("" = mm assumed); `source` names them in the message.
formats::Result<UnitScale> unit_scale(const std::string& units, const std::string& source);

}  // namespace markerfill::app
