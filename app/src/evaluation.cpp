#include "markerfill/app/evaluation.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

#include "markerfill/app/trial_units.hpp"
#include "markerfill/engine/streaming_filler.hpp"
#include "markerfill/formats/trial_io.hpp"

namespace markerfill::app {

namespace {

constexpr double assumed_rate_hz = 120.0;  // as streaming_defaults for an unknown rate

std::vector<std::string> split_list(const std::string& text) {
  std::vector<std::string> items;
  std::string item;
  std::istringstream stream(text);
  while (std::getline(stream, item, ',')) {
    const auto first = item.find_first_not_of(" \t");
    const auto last = item.find_last_not_of(" \t");
    items.push_back(first == std::string::npos ? std::string()
                                               : item.substr(first, last - first + 1));
  }
  return items;
}

// Parses a whole string as a finite double; std::nullopt otherwise.
std::optional<double> parse_number(const std::string& text) {
  if (text.empty()) return std::nullopt;
  char* end = nullptr;
  const double value = std::strtod(text.c_str(), &end);
  if (end != text.c_str() + text.size() || !std::isfinite(value)) return std::nullopt;
  return value;
}

std::string format_number(double value, int decimals) {
  if (!std::isfinite(value)) return "-";
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%.*f", decimals, value);
  return buffer;
}

std::string json_number(double value) {
  if (!std::isfinite(value)) return "null";
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%.9g", value);
  return buffer;
}

std::string json_string(const std::string& text) {
  std::string out = "\"";
  for (const char c : text) {
    switch (c) {
      case '"':
        out += "\\\"";
        break;
      case '\\':
        out += "\\\\";
        break;
      case '\n':
        out += "\\n";
        break;
      case '\t':
        out += "\\t";
        break;
      default:
        if (static_cast<unsigned char>(c) < 0x20) {
          char buffer[8];
          std::snprintf(buffer, sizeof buffer, "\\u%04x", static_cast<unsigned>(c));
          out += buffer;
        } else {
          out += c;
        }
    }
  }
  return out + "\"";
}

std::string coverage_text(double fraction) {
  return fraction < 0.0 ? std::string("-") : format_number(100.0 * fraction, 1) + "%";
}

}  // namespace

Eigen::Index GapLengthSpec::frames(double rate_hz) const {
  if (!seconds) return std::max<Eigen::Index>(1, std::lround(value));
  const double rate = rate_hz > 0.0 ? rate_hz : assumed_rate_hz;
  return std::max<Eigen::Index>(1, std::lround(value * rate));
}

Expected<void, Error> parse_gap_lengths(const std::string& text, std::vector<GapLengthSpec>& out) {
  out.clear();
  for (const std::string& item : split_list(text)) {
    GapLengthSpec spec;
    spec.label = item;
    std::string number = item;
    if (!number.empty() && (number.back() == 's' || number.back() == 'S')) {
      spec.seconds = true;
      number.pop_back();
    }
    const std::optional<double> value = parse_number(number);
    if (!value || *value <= 0.0) {
      return Error{"--gaps: '" + item +
                   "' is not a positive frame count or duration (e.g. 60 or 0.5s)"};
    }
    if (!spec.seconds && *value != std::floor(*value)) {
      return Error{"--gaps: '" + item + "' is not a whole number of frames (add 's' for seconds)"};
    }
    spec.value = *value;
    out.push_back(spec);
  }
  if (out.empty()) return Error{"--gaps: no gap length given"};
  return {};
}

Expected<void, Error> parse_marker_specs(const std::string& text, std::vector<MarkerSpec>& out) {
  out.clear();
  for (const std::string& item : split_list(text)) {
    MarkerSpec spec;
    spec.label = item;
    if (item == "all" || item == "blackout") {
      spec.label = "all";
      spec.count = 0;
    } else {
      const std::optional<double> value = parse_number(item);
      if (!value || *value < 1.0 || *value != std::floor(*value) || *value > 1e6) {
        return Error{"--markers: '" + item + "' is not a positive marker count or 'all'"};
      }
      spec.count = static_cast<Eigen::Index>(*value);
    }
    out.push_back(spec);
  }
  if (out.empty()) return Error{"--markers: no marker count given"};
  return {};
}

Expected<void, Error> parse_method_list(const std::string& text, std::vector<std::string>& out) {
  out.clear();
  const std::vector<std::string>& known = evaluation_method_names();
  std::vector<std::string> requested = split_list(text);
  if (text == "all") requested = known;
  for (const std::string& name : requested) {
    if (std::find(known.begin(), known.end(), name) == known.end()) {
      std::string list;
      for (const std::string& k : known) list += (list.empty() ? "" : ", ") + k;
      return Error{"--methods: unknown method '" + name + "' (known: " + list + ", all)"};
    }
    if (std::find(out.begin(), out.end(), name) == out.end()) out.push_back(name);
  }
  if (out.empty()) return Error{"--methods: no method given"};
  return {};
}

EvaluationReport run_evaluation(const std::vector<EvaluationTrial>& trials,
                                const EvaluationConfig& config) {
  EvaluationReport report;
  report.methods = config.methods;
  report.repeats = config.repeats;
  report.seed = config.seed;
  std::vector<EvaluationMethod> methods;
  bool any_streaming = false;
  for (const std::string& name : config.methods) {
    std::optional<EvaluationMethod> method = make_evaluation_method(name);
    if (!method) continue;  // parse_method_list rejects unknown names before this
    report.method_has_sd.push_back(method->has_sd);
    any_streaming = any_streaming || streaming_lag_s(name).has_value();
    methods.push_back(std::move(*method));
  }
  report.methods.clear();
  for (const EvaluationMethod& m : methods) report.methods.push_back(m.name);
  report.timing.resize(methods.size());

  const std::size_t condition_count = config.gaps.size() * config.markers.size();
  std::vector<std::vector<ErrorAccumulator>> accumulators(
      condition_count, std::vector<ErrorAccumulator>(methods.size()));
  std::vector<double> gap_frames_sum(condition_count, 0.0);
  std::vector<double> gap_seconds_sum(condition_count, 0.0);
  report.conditions.resize(condition_count);
  for (std::size_t g = 0; g < config.gaps.size(); ++g) {
    for (std::size_t k = 0; k < config.markers.size(); ++k) {
      ConditionResult& condition = report.conditions[g * config.markers.size() + k];
      condition.gap_label = config.gaps[g].label;
      condition.markers_label = config.markers[k].label;
    }
  }

  const std::int64_t progress_total =
      static_cast<std::int64_t>(trials.size()) * std::max(0L, config.repeats);
  std::int64_t progress_done = 0;
  for (std::size_t f = 0; f < trials.size(); ++f) {
    const EvaluationTrial& trial = trials[f];
    TrialInfo info{trial.name, trial.frames_mm.rows(), trial.frames_mm.cols() / 3, trial.rate_hz,
                   0};
    const double rate_hz = trial.rate_hz > 0.0 ? trial.rate_hz : assumed_rate_hz;
    if (trial.rate_hz <= 0.0) {
      report.notes.push_back(trial.name + ": frame rate unknown; 120 Hz assumed");
    }
    // Streaming methods learn their model from the first 2 s: gaps start after the warm-up so
    // that every method is scored on the same hidden samples.
    const Eigen::Index earliest =
        any_streaming ? engine::streaming_defaults(rate_hz, 0.0).warmup_frames : 1;
    const GapPlanner planner(trial.frames_mm, earliest);

    std::vector<GapRequest> requests;
    std::vector<std::size_t> request_condition;
    Eigen::Index margin = 1;
    for (std::size_t g = 0; g < config.gaps.size(); ++g) {
      for (std::size_t k = 0; k < config.markers.size(); ++k) {
        const GapRequest request{config.gaps[g].frames(rate_hz), config.markers[k].count};
        if (!planner.feasible(request)) {
          report.notes.push_back(
              trial.name + ": gap " + config.gaps[g].label + " (" +
              std::to_string(request.length_frames) + " frames), markers " +
              config.markers[k].label + ": no interior interval where the markers are observed" +
              (any_streaming ? " after the streaming warm-up" : "") + "; skipped");
          continue;
        }
        requests.push_back(request);
        request_condition.push_back(g * config.markers.size() + k);
        margin = std::max(margin, request.length_frames);
      }
    }
    if (requests.empty()) {
      report.notes.push_back(trial.name + ": no condition can be simulated; file skipped");
      progress_done += std::max(0L, config.repeats);
      if (config.progress) config.progress(progress_done, progress_total);
      report.trials.push_back(info);
      continue;
    }

    std::vector<std::vector<ErrorAccumulator>> trial_accumulators(
        condition_count, std::vector<ErrorAccumulator>(methods.size()));
    std::vector<std::int64_t> trial_gaps(condition_count, 0);
    for (long r = 0; r < config.repeats; ++r) {
      GapRng rng(derive_seed(config.seed, f, static_cast<std::uint64_t>(r)));
      const std::vector<PunchedTrial> punched =
          simulate_repeat(trial.frames_mm, planner, requests, margin, config.gaps_per_trial, rng);
      for (const PunchedTrial& copy : punched) {
        ++info.punched_trials;
        const std::size_t first_gap = report.per_gap.size();
        for (const SimulatedGap& gap : copy.gaps) {
          const std::size_t c = request_condition[gap.condition];
          report.per_gap.push_back(GapResult{trial.name, report.conditions[c].gap_label,
                                             report.conditions[c].markers_label, r, gap.start_frame,
                                             gap.length_frames, gap.markers,
                                             std::vector<double>(methods.size(), 0.0),
                                             std::vector<std::int64_t>(methods.size(), 0)});
        }
        for (std::size_t m = 0; m < methods.size(); ++m) {
          const auto start = std::chrono::steady_clock::now();
          const MethodOutput output = methods[m].run(copy.frames, rate_hz);
          const double seconds =
              std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
          MethodTiming& timing = report.timing[m];
          ++timing.fills;
          timing.seconds += seconds;
          timing.frames += copy.frames.rows();
          const bool with_sd = output.sd.rows() == copy.frames.rows();
          for (std::size_t g = 0; g < copy.gaps.size(); ++g) {
            const SimulatedGap& gap = copy.gaps[g];
            const std::size_t c = request_condition[gap.condition];
            ErrorAccumulator& acc = accumulators[c][m];
            ErrorAccumulator& trial_acc = trial_accumulators[c][m];
            ErrorAccumulator gap_acc;
            for (Eigen::Index t = gap.start_frame; t < gap.start_frame + gap.length_frames; ++t) {
              for (Eigen::Index marker : gap.markers) {
                const Eigen::Vector3d truth =
                    trial.frames_mm.block<1, 3>(t, 3 * marker).transpose();
                const Eigen::Vector3d estimate =
                    output.positions.block<1, 3>(t, 3 * marker).transpose();
                const double sd =
                    with_sd ? output.sd(t, marker) : std::numeric_limits<double>::quiet_NaN();
                acc.add(truth, estimate, sd);
                trial_acc.add(truth, estimate, sd);
                gap_acc.add(truth, estimate, sd);
              }
            }
            const ErrorSummary gap_summary = gap_acc.summary();
            GapResult& gap_result = report.per_gap[first_gap + g];
            gap_result.filled_samples[m] = gap_summary.samples;
            gap_result.mean_mm[m] = gap_summary.samples > 0
                                        ? gap_summary.mean_mm
                                        : std::numeric_limits<double>::quiet_NaN();
          }
        }
        for (const SimulatedGap& gap : copy.gaps) {
          const std::size_t c = request_condition[gap.condition];
          ++report.conditions[c].gaps;
          ++trial_gaps[c];
          gap_frames_sum[c] += static_cast<double>(gap.length_frames);
          gap_seconds_sum[c] += static_cast<double>(gap.length_frames) / rate_hz;
        }
      }
      ++progress_done;
      if (config.progress) config.progress(progress_done, progress_total);
    }
    for (std::size_t c = 0; c < condition_count; ++c) {
      if (trial_gaps[c] == 0) continue;
      TrialConditionResult row{trial.name,
                               report.conditions[c].gap_label,
                               report.conditions[c].markers_label,
                               trial_gaps[c],
                               {}};
      for (std::size_t m = 0; m < methods.size(); ++m) {
        ErrorSummary summary = trial_accumulators[c][m].summary();
        if (!report.method_has_sd[m]) {
          summary.coverage_1sd = -1.0;
          summary.coverage_2sd = -1.0;
        }
        row.methods.push_back(summary);
      }
      report.per_trial.push_back(std::move(row));
    }
    report.trials.push_back(info);
  }

  for (std::size_t c = 0; c < condition_count; ++c) {
    ConditionResult& condition = report.conditions[c];
    if (condition.gaps > 0) {
      condition.mean_gap_frames = gap_frames_sum[c] / static_cast<double>(condition.gaps);
      condition.mean_gap_s = gap_seconds_sum[c] / static_cast<double>(condition.gaps);
    }
    for (std::size_t m = 0; m < methods.size(); ++m) {
      ErrorSummary summary = accumulators[c][m].summary();
      if (!report.method_has_sd[m]) {
        summary.coverage_1sd = -1.0;
        summary.coverage_2sd = -1.0;
      }
      condition.methods.push_back(summary);
    }
  }
  return report;
}

std::string markdown_report(const EvaluationReport& report, bool with_timing) {
  std::ostringstream md;
  md << "# markerfill evaluate\n\n";
  md << "Simulated gaps (seed " << report.seed << ", " << report.repeats
     << " repeats per condition). Errors are 3-D Euclidean distances in mm over the hidden "
        "samples; coverage is per axis: the fraction of hidden coordinates with |error| <= "
        "k * reported 1 sd.\n\n";
  md << "| file | frames | markers | rate (Hz) | punched trials |\n|---|---:|---:|---:|---:|\n";
  for (const TrialInfo& t : report.trials) {
    md << "| " << t.name << " | " << t.frames << " | " << t.markers << " | "
       << (t.rate_hz > 0.0 ? format_number(t.rate_hz, 1) : std::string("?")) << " | "
       << t.punched_trials << " |\n";
  }
  md << "\n## Mean error (mm)\n\n| gap | markers | gaps |";
  for (const std::string& name : report.methods) md << " " << name << " |";
  md << "\n|---|---|---:|";
  for (std::size_t m = 0; m < report.methods.size(); ++m) md << "---:|";
  md << "\n";
  for (const ConditionResult& c : report.conditions) {
    if (c.gaps == 0) continue;
    md << "| " << c.gap_label << " | " << c.markers_label << " | " << c.gaps << " |";
    for (const ErrorSummary& s : c.methods) {
      md << " " << (s.samples > 0 ? format_number(s.mean_mm, 2) : std::string("-")) << " |";
    }
    md << "\n";
  }
  if (report.trials.size() > 1 && !report.per_trial.empty()) {
    md << "\n## Mean error per trial (mm)\n\n| file | gap | markers | gaps |";
    for (const std::string& name : report.methods) md << " " << name << " |";
    md << "\n|---|---|---|---:|";
    for (std::size_t m = 0; m < report.methods.size(); ++m) md << "---:|";
    md << "\n";
    for (const TrialConditionResult& r : report.per_trial) {
      md << "| " << r.trial << " | " << r.gap_label << " | " << r.markers_label << " | " << r.gaps
         << " |";
      for (const ErrorSummary& s : r.methods) {
        md << " " << (s.samples > 0 ? format_number(s.mean_mm, 2) : std::string("-")) << " |";
      }
      md << "\n";
    }
    bool any_sd = false;
    for (bool has : report.method_has_sd) any_sd = any_sd || has;
    if (any_sd) {
      md << "\n## Coverage per trial (% of hidden coordinates within 1 sd / 2 sd)\n\n"
            "| file | gap | markers |";
      for (std::size_t m = 0; m < report.methods.size(); ++m) {
        if (report.method_has_sd[m]) md << " " << report.methods[m] << " |";
      }
      md << "\n|---|---|---|";
      for (bool has : report.method_has_sd) md << (has ? "---:|" : "");
      md << "\n";
      for (const TrialConditionResult& r : report.per_trial) {
        md << "| " << r.trial << " | " << r.gap_label << " | " << r.markers_label << " |";
        for (std::size_t m = 0; m < r.methods.size(); ++m) {
          if (!report.method_has_sd[m]) continue;
          const ErrorSummary& s = r.methods[m];
          md << " "
             << (s.coverage_1sd < 0.0 ? std::string("-")
                                      : format_number(100.0 * s.coverage_1sd, 0) + " / " +
                                            format_number(100.0 * s.coverage_2sd, 0))
             << " |";
        }
        md << "\n";
      }
    }
  }
  md << "\n## All metrics\n\n"
        "| gap | gap (s) | markers | method | samples | unfilled | mean (mm) | RMSE (mm) | "
        "p95 (mm) | max (mm) | within 1 sd | within 2 sd |\n"
        "|---|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---:|\n";
  for (const ConditionResult& c : report.conditions) {
    if (c.gaps == 0) continue;
    for (std::size_t m = 0; m < report.methods.size(); ++m) {
      const ErrorSummary& s = c.methods[m];
      md << "| " << c.gap_label << " | " << format_number(c.mean_gap_s, 3) << " | "
         << c.markers_label << " | " << report.methods[m] << " | " << s.samples << " | "
         << s.unfilled << " | " << format_number(s.mean_mm, 2) << " | "
         << format_number(s.rmse_mm, 2) << " | " << format_number(s.p95_mm, 2) << " | "
         << format_number(s.max_mm, 2) << " | " << coverage_text(s.coverage_1sd) << " | "
         << coverage_text(s.coverage_2sd) << " |\n";
    }
  }
  if (with_timing) {
    md << "\n## Time per punched trial\n\n| method | fills | mean frames | mean time (ms) | "
          "frames/s |\n|---|---:|---:|---:|---:|\n";
    for (std::size_t m = 0; m < report.methods.size(); ++m) {
      const MethodTiming& t = report.timing[m];
      const double fills = static_cast<double>(std::max<std::int64_t>(1, t.fills));
      md << "| " << report.methods[m] << " | " << t.fills << " | "
         << format_number(static_cast<double>(t.frames) / fills, 0) << " | "
         << format_number(1000.0 * t.seconds / fills, 2) << " | "
         << format_number(t.seconds > 0.0 ? static_cast<double>(t.frames) / t.seconds : 0.0, 0)
         << " |\n";
    }
  }
  if (!report.notes.empty()) {
    md << "\n## Notes\n\n";
    for (const std::string& note : report.notes) md << "- " << note << "\n";
  }
  return md.str();
}

namespace {

// A CSV field, quoted when it holds a separator, quote or line break (RFC 4180).
std::string csv_field(const std::string& text) {
  if (text.find_first_of(",\"\r\n") == std::string::npos) return text;
  std::string quoted = "\"";
  for (const char c : text) quoted += c == '"' ? std::string("\"\"") : std::string(1, c);
  return quoted + "\"";
}

}  // namespace

std::string gaps_csv_report(const EvaluationReport& report) {
  std::ostringstream csv;
  csv << "file,gap,markers,repeat,start_frame,length_frames,hidden_markers";
  for (const std::string& name : report.methods) csv << "," << name << "_mean_mm";
  for (const std::string& name : report.methods) csv << "," << name << "_filled";
  csv << "\n";
  for (const GapResult& g : report.per_gap) {
    csv << csv_field(g.trial) << "," << csv_field(g.gap_label) << "," << g.markers_label << ","
        << g.repeat << "," << g.start_frame << "," << g.length_frames << ",";
    for (std::size_t i = 0; i < g.markers.size(); ++i) csv << (i ? " " : "") << g.markers[i];
    for (double mean : g.mean_mm) csv << "," << (std::isfinite(mean) ? json_number(mean) : "");
    for (std::int64_t n : g.filled_samples) csv << "," << n;
    csv << "\n";
  }
  return csv.str();
}

std::string json_report(const EvaluationReport& report, bool with_timing) {
  std::ostringstream js;
  js << "{\n  \"seed\": " << report.seed << ",\n  \"repeats\": " << report.repeats
     << ",\n  \"methods\": [";
  for (std::size_t m = 0; m < report.methods.size(); ++m) {
    js << (m ? ", " : "") << json_string(report.methods[m]);
  }
  js << "],\n  \"trials\": [";
  for (std::size_t i = 0; i < report.trials.size(); ++i) {
    const TrialInfo& t = report.trials[i];
    js << (i ? "," : "") << "\n    {\"file\": " << json_string(t.name)
       << ", \"frames\": " << t.frames << ", \"markers\": " << t.markers
       << ", \"rate_hz\": " << json_number(t.rate_hz)
       << ", \"punched_trials\": " << t.punched_trials << "}";
  }
  js << "\n  ],\n  \"conditions\": [";
  bool first_condition = true;
  for (const ConditionResult& c : report.conditions) {
    js << (first_condition ? "" : ",") << "\n    {\"gap\": " << json_string(c.gap_label)
       << ", \"markers\": " << json_string(c.markers_label) << ", \"gaps\": " << c.gaps
       << ", \"mean_gap_frames\": " << json_number(c.mean_gap_frames)
       << ", \"mean_gap_s\": " << json_number(c.mean_gap_s) << ", \"results\": {";
    first_condition = false;
    for (std::size_t m = 0; m < report.methods.size(); ++m) {
      const ErrorSummary& s = c.methods[m];
      const bool any = s.samples > 0;
      js << (m ? "," : "") << "\n      " << json_string(report.methods[m])
         << ": {\"samples\": " << s.samples << ", \"unfilled\": " << s.unfilled
         << ", \"mean_mm\": " << (any ? json_number(s.mean_mm) : "null")
         << ", \"rmse_mm\": " << (any ? json_number(s.rmse_mm) : "null")
         << ", \"p95_mm\": " << (any ? json_number(s.p95_mm) : "null")
         << ", \"max_mm\": " << (any ? json_number(s.max_mm) : "null")
         << ", \"within_1sd\": " << (s.coverage_1sd < 0.0 ? "null" : json_number(s.coverage_1sd))
         << ", \"within_2sd\": " << (s.coverage_2sd < 0.0 ? "null" : json_number(s.coverage_2sd))
         << "}";
    }
    js << "\n    }}";
  }
  js << "\n  ],\n  \"per_trial\": [";
  for (std::size_t i = 0; i < report.per_trial.size(); ++i) {
    const TrialConditionResult& r = report.per_trial[i];
    js << (i ? "," : "") << "\n    {\"file\": " << json_string(r.trial)
       << ", \"gap\": " << json_string(r.gap_label)
       << ", \"markers\": " << json_string(r.markers_label) << ", \"gaps\": " << r.gaps
       << ", \"results\": {";
    for (std::size_t m = 0; m < report.methods.size(); ++m) {
      const ErrorSummary& s = r.methods[m];
      js << (m ? ", " : "") << json_string(report.methods[m]) << ": {\"samples\": " << s.samples
         << ", \"mean_mm\": " << (s.samples > 0 ? json_number(s.mean_mm) : "null")
         << ", \"within_1sd\": " << (s.coverage_1sd < 0.0 ? "null" : json_number(s.coverage_1sd))
         << ", \"within_2sd\": " << (s.coverage_2sd < 0.0 ? "null" : json_number(s.coverage_2sd))
         << "}";
    }
    js << "}}";
  }
  js << (report.per_trial.empty() ? "" : "\n  ") << "]";
  if (with_timing) {
    js << ",\n  \"timing\": {";
    for (std::size_t m = 0; m < report.methods.size(); ++m) {
      const MethodTiming& t = report.timing[m];
      js << (m ? "," : "") << "\n    " << json_string(report.methods[m])
         << ": {\"fills\": " << t.fills << ", \"frames\": " << t.frames
         << ", \"seconds\": " << json_number(t.seconds) << ", \"ms_per_fill\": "
         << json_number(t.fills > 0 ? 1000.0 * t.seconds / static_cast<double>(t.fills) : 0.0)
         << "}";
    }
    js << "\n  }";
  }
  js << ",\n  \"notes\": [";
  for (std::size_t i = 0; i < report.notes.size(); ++i) {
    js << (i ? "," : "") << "\n    " << json_string(report.notes[i]);
  }
  js << (report.notes.empty() ? "" : "\n  ") << "]\n}\n";
  return js.str();
}

Expected<void, Error> write_plot(const EvaluationReport& report, const std::string& png_path) {
  if (std::system("command -v gnuplot >/dev/null 2>&1") != 0) {
    return Error{"gnuplot not found; plot skipped (apt-get install gnuplot-nox)"};
  }
  std::vector<std::string> marker_labels;
  for (const ConditionResult& c : report.conditions) {
    if (std::find(marker_labels.begin(), marker_labels.end(), c.markers_label) ==
        marker_labels.end()) {
      marker_labels.push_back(c.markers_label);
    }
  }
  const std::filesystem::path png(png_path);
  const std::filesystem::path data_path = std::filesystem::path(png_path).replace_extension(".dat");
  const std::filesystem::path script_path =
      std::filesystem::path(png_path).replace_extension(".gp");
  {
    // One block per marker condition (separated by two blank lines, gnuplot's `index`):
    // gap seconds, then the mean error of each method (NaN where it has none).
    std::ofstream data(data_path);
    if (!data) return Error{"cannot write " + data_path.string()};
    data << "# gap_s";
    for (const std::string& name : report.methods) data << " " << name;
    data << "\n";
    for (const std::string& label : marker_labels) {
      data << "# markers " << label << "\n";
      for (const ConditionResult& c : report.conditions) {
        if (c.markers_label != label || c.gaps == 0) continue;
        data << json_number(c.mean_gap_s);
        for (const ErrorSummary& s : c.methods) {
          data << " " << (s.samples > 0 ? json_number(s.mean_mm) : std::string("NaN"));
        }
        data << "\n";
      }
      data << "\n\n";
    }
  }
  {
    std::ofstream script(script_path);
    if (!script) return Error{"cannot write " + script_path.string()};
    const std::size_t panels = std::max<std::size_t>(1, marker_labels.size());
    script << "set terminal png size " << 420 * panels + 200 << ",520 noenhanced\n"
           << "set output '" << png.string() << "'\n"
           << "set multiplot layout 1," << panels
           << " title 'markerfill evaluate: mean 3-D error of "
              "hidden samples'\n"
           << "set logscale xy\nset grid\nset key top left font ',8'\n"
           << "set xlabel 'gap length (s)'\nset ylabel 'mean error (mm)'\n";
    for (std::size_t i = 0; i < marker_labels.size(); ++i) {
      script << "set title '"
             << (marker_labels[i] == "all" ? std::string("blackout (all markers)")
                                           : marker_labels[i] + " marker(s) hidden")
             << "'\nplot ";
      for (std::size_t m = 0; m < report.methods.size(); ++m) {
        script << (m ? ", " : "") << "'" << data_path.string() << "' index " << i
               << " using 1:" << m + 2 << " with linespoints title '" << report.methods[m] << "'";
      }
      script << "\n";
    }
    script << "unset multiplot\n";
  }
  const std::string command = "gnuplot '" + script_path.string() + "' 2>&1";
  if (std::system(command.c_str()) != 0) return Error{"gnuplot failed on " + script_path.string()};
  return {};
}

Expected<EvaluationInput, Error> read_evaluation_trial(const std::string& path,
                                                       const std::string& fallback_units,
                                                       double fallback_rate_hz) {
  formats::ReadOptions read_options;
  read_options.fallback_units = fallback_units;
  read_options.fallback_rate_hz = fallback_rate_hz;
  formats::Result<formats::Trial> read = formats::read_trial(path, read_options);
  if (!read) return Error{read.error().message};
  const formats::Result<UnitScale> scale = unit_scale(*read, path);
  if (!scale) return Error{scale.error().message};
  EvaluationInput input;
  input.units_assumed = scale->assumed;
  input.trial.name = std::filesystem::path(path).filename().string();
  input.trial.frames_mm = read->positions * scale->mm_per_unit;
  input.trial.rate_hz = read->rate_hz;
  return input;
}

}  // namespace markerfill::app
