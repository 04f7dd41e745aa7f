#include "fill_adapter.hpp"

#include <cctype>
#include <string_view>
#include <utility>

#include "markerfill/app/trial_units.hpp"

namespace markerfill::python {

std::string python_message(const std::string& cli_message) {
  // Flags of `fill` and `evaluate` that markerfill.fill / evaluate / read take as arguments.
  static constexpr std::pair<std::string_view, std::string_view> names[] = {
      {"--method", "method"},     {"--methods", "methods"},   {"--lag", "lag"},
      {"--warmup", "warmup"},     {"--rank", "rank"},         {"--tol", "tol"},
      {"--sigma-r", "sigma_r"},   {"--training", "training"}, {"--process-noise", "process_noise"},
      {"--max-gap", "max_gap_s"}, {"--edges", "edges"},       {"--gaps", "gaps"},
      {"--markers", "markers"},   {"--units", "units="},      {"--rate HZ", "rate=HZ"},
      {"--rate", "rate"},
  };
  std::string out;
  out.reserve(cli_message.size());
  std::size_t i = 0;
  while (i < cli_message.size()) {
    bool replaced = false;
    if (cli_message.compare(i, 2, "--") == 0 && (i == 0 || cli_message[i - 1] != '-')) {
      for (const auto& [flag, argument] : names) {
        const std::size_t end = i + flag.size();
        const bool word_ends = end == cli_message.size() ||
                               !(std::isalnum(static_cast<unsigned char>(cli_message[end])) ||
                                 cli_message[end] == '-');
        if (cli_message.compare(i, flag.size(), flag) == 0 && word_ends) {
          out += argument;
          i = end;
          replaced = true;
          break;
        }
      }
    }
    if (!replaced) out += cli_message[i++];
  }
  return out;
}

double millimetres_per_unit_or_throw(const std::string& units, const std::string& source) {
  const formats::Result<app::UnitScale> scale = app::unit_scale(units, source);
  if (!scale) throw Error(scale.error().message);
  return scale->mm_per_unit;
}

app::FillPlan fill_plan(std::optional<long> lag, std::optional<long> warmup,
                        std::optional<double> tol, std::optional<long> rank, double sigma_r,
                        const std::string& training, const std::string& process_noise,
                        bool model_estimate, bool no_refit, const std::string& method,
                        std::optional<double> max_gap_s, std::optional<std::string> edges) {
  app::FillRequest request;
  if (!method.empty()) request.method = method;
  request.lag_frames = lag;
  request.warmup_frames = warmup;
  request.tol = tol;
  request.rank = rank;
  request.sigma_r = sigma_r;
  request.training = training;
  request.process_noise = process_noise;
  request.model_estimate = model_estimate;
  request.no_refit = no_refit;
  request.max_gap_s = max_gap_s;
  request.edges = std::move(edges);
  Expected<app::FillPlan, markerfill::Error> plan = request.validate();
  if (!plan) throw Error(plan.error().message);
  return std::move(plan).value();
}

}  // namespace markerfill::python
