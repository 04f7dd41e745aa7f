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

}  // namespace markerfill::formats
