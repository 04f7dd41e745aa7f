#include "markerfill/app/model_schedule.hpp"

#include <fstream>
#include <nlohmann/json.hpp>

namespace markerfill::app {

std::optional<std::vector<engine::ModelSpan>> read_model_schedule(const std::string& path) {
  std::ifstream in(path);
  if (!in) return std::nullopt;
  const nlohmann::json json = nlohmann::json::parse(in, nullptr, false);
  if (json.is_discarded()) return std::nullopt;
  const nlohmann::json& spans =
      json.is_object() && json.contains("schedule") ? json["schedule"] : json;
  if (!spans.is_array()) return std::nullopt;
  std::vector<engine::ModelSpan> out;
  for (const nlohmann::json& span : spans) {
    if (!span.is_object()) return std::nullopt;
    for (const char* key : {"version", "first_frame", "snapshot_frame"}) {
      if (!span.contains(key) || !span[key].is_number_integer()) return std::nullopt;
    }
    out.push_back(engine::ModelSpan{span["version"].get<std::uint32_t>(),
                                    span["first_frame"].get<std::int64_t>(),
                                    span["snapshot_frame"].get<std::int64_t>()});
  }
  return out;
}

}  // namespace markerfill::app
