#include "markerfill/app/trial_units.hpp"

namespace markerfill::app {

formats::Result<UnitScale> unit_scale(const formats::Trial& trial, const std::string& path) {
  return unit_scale(trial.units, path);
}

formats::Result<UnitScale> unit_scale(const std::string& units, const std::string& path) {
  UnitScale scale;
  scale.units = units;
  if (units.empty()) {
    scale.units = "mm";
    scale.assumed = true;
  }
  const std::optional<double> mm = formats::millimetres_per_unit(scale.units);
  if (!mm) {
    return formats::io_error(path, "unknown length unit '" + scale.units + "' (use mm, cm or m)");
  }
  scale.mm_per_unit = *mm;
  return scale;
}

}  // namespace markerfill::app
