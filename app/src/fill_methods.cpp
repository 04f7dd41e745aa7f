#include "markerfill/app/fill_methods.hpp"

#include <array>
#include <utility>

namespace markerfill::app {
namespace {

constexpr std::array<std::pair<const char*, engine::FillMethod>, 4> fill_methods = {{
    {"subspace", engine::FillMethod::subspace},
    {"relational", engine::FillMethod::relational},
    {"exemplar", engine::FillMethod::exemplar},
    {"fused", engine::FillMethod::fused},
}};

}  // namespace

const std::vector<std::string>& fill_method_names() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> out;
    for (const auto& [name, method] : fill_methods) out.emplace_back(name);
    return out;
  }();
  return names;
}

std::optional<engine::FillMethod> fill_method_from_name(std::string_view name) {
  for (const auto& [known, method] : fill_methods) {
    if (name == known) return method;
  }
  return std::nullopt;
}

std::string fill_method_choices() {
  std::string out;
  for (std::size_t i = 0; i < fill_methods.size(); ++i) {
    if (i > 0) out += i + 1 == fill_methods.size() ? " or " : ", ";
    out += fill_methods[i].first;
  }
  return out;
}

}  // namespace markerfill::app
