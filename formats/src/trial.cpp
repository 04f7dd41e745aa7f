#include "markerfill/formats/trial.hpp"

#include <algorithm>
#include <cctype>

namespace markerfill::formats {

std::optional<double> millimetres_per_unit(const std::string& units) {
  std::string u;
  for (char c : units) {
    if (!std::isspace(static_cast<unsigned char>(c))) {
      u.push_back(static_cast<char>(std::tolower(static_cast<unsigned char>(c))));
    }
  }
  if (u == "mm" || u == "millimeter" || u == "millimeters" || u == "millimetre" ||
      u == "millimetres") {
    return 1.0;
  }
  if (u == "cm" || u == "centimeter" || u == "centimeters" || u == "centimetre" ||
      u == "centimetres") {
    return 10.0;
  }
  if (u == "m" || u == "meter" || u == "meters" || u == "metre" || u == "metres") {
    return 1000.0;
  }
  return std::nullopt;
}

Expected<void, Error> check_shape(const Trial& trial) {
  const std::ptrdiff_t frames = trial.positions.rows();
  const std::ptrdiff_t markers = trial.marker_count();
  if (trial.positions.cols() != 3 * markers) {
    return Error{"positions have " + std::to_string(trial.positions.cols()) +
                 " columns but there are " + std::to_string(markers) +
                 " labels (need 3 per marker)"};
  }
  if (!trial.states.empty() && trial.states.size() != static_cast<std::size_t>(frames * markers)) {
    return Error{"states hold " + std::to_string(trial.states.size()) +
                 " entries, expected frames x markers = " + std::to_string(frames * markers)};
  }
  if (!trial.predictors.empty() &&
      trial.predictors.size() != static_cast<std::size_t>(frames * markers)) {
    return Error{"predictors hold " + std::to_string(trial.predictors.size()) +
                 " entries, expected frames x markers = " + std::to_string(frames * markers)};
  }
  if (trial.sd.size() != 0 && (trial.sd.rows() != frames || trial.sd.cols() != markers)) {
    return Error{"sd is " + std::to_string(trial.sd.rows()) + " x " +
                 std::to_string(trial.sd.cols()) + ", expected " + std::to_string(frames) + " x " +
                 std::to_string(markers)};
  }
  if (trial.residuals.size() != 0 &&
      (trial.residuals.rows() != frames || trial.residuals.cols() != markers)) {
    return Error{"residuals are " + std::to_string(trial.residuals.rows()) + " x " +
                 std::to_string(trial.residuals.cols()) + ", expected " + std::to_string(frames) +
                 " x " + std::to_string(markers)};
  }
  if (!trial.descriptions.empty() &&
      trial.descriptions.size() != static_cast<std::size_t>(markers)) {
    return Error{"there are " + std::to_string(trial.descriptions.size()) + " descriptions for " +
                 std::to_string(markers) + " markers"};
  }
  return {};
}

std::ptrdiff_t missing_sample_count(const Trial& trial) {
  std::ptrdiff_t missing = 0;
  const std::ptrdiff_t markers = trial.positions.cols() / 3;
  for (std::ptrdiff_t f = 0; f < trial.positions.rows(); ++f) {
    for (std::ptrdiff_t m = 0; m < markers; ++m) {
      if (!engine::marker_observed(trial.positions, f, m)) {
        ++missing;
      }
    }
  }
  return missing;
}

std::vector<engine::SampleState> states_from_residuals(const Trial& trial) {
  const std::ptrdiff_t frames = trial.frame_count();
  const std::ptrdiff_t markers = trial.marker_count();
  if (!trial.states.empty() || trial.residuals.rows() != frames ||
      trial.residuals.cols() != markers || trial.positions.cols() != 3 * markers) {
    return {};
  }
  std::vector<engine::SampleState> states(static_cast<std::size_t>(frames * markers));
  bool informative = false;
  for (std::ptrdiff_t f = 0; f < frames; ++f) {
    for (std::ptrdiff_t m = 0; m < markers; ++m) {
      engine::SampleState state = engine::SampleState::missing;
      if (engine::marker_observed(trial.positions, f, m)) {
        const bool modelled = trial.residuals(f, m) == 0.0;
        informative = informative || !modelled;
        state = modelled ? engine::SampleState::filled : engine::SampleState::observed;
      }
      states[static_cast<std::size_t>(f * markers + m)] = state;
    }
  }
  if (!informative) {
    return {};
  }
  return states;
}

}  // namespace markerfill::formats
