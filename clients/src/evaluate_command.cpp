#include "evaluate_command.hpp"

#include <algorithm>
#include <cstdio>
#include <fstream>

#include "markerfill/app/evaluation.hpp"
#include "progress.hpp"

namespace markerfill::clients {

CLI::App* add_evaluate_command(CLI::App& app, EvaluateArgs& args) {
  CLI::App* cmd = app.add_subcommand(
      "evaluate",
      "Accuracy against baselines: simulate gaps on real recordings (hide k markers over a "
      "random interior interval, or all of them), fill with each method, report errors.");
  cmd->add_option("files", args.inputs, "Recordings (.c3d, .trc, .csv)")->required();
  cmd->add_option("--gaps", args.gaps, "Gap lengths: frames, or seconds with 's' (0.5s)")
      ->capture_default_str();
  cmd->add_option("--markers", args.markers,
                  "Hidden marker counts; 'all' (or 'blackout') hides every marker")
      ->capture_default_str();
  cmd->add_option("--repeats", args.repeats, "Random gaps per condition and file")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--seed", args.seed, "Random seed")->capture_default_str();
  std::string names;
  for (const std::string& n : app::evaluation_method_names())
    names += (names.empty() ? "" : ",") + n;
  cmd->add_option("--methods", args.methods, "Comma-separated methods, or all: " + names)
      ->capture_default_str();
  cmd->add_option("--gaps-per-trial", args.gaps_per_trial,
                  "Most simulated gaps per punched trial copy (0 = as many as fit without "
                  "overlap; 1 = one gap per fill)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--out", args.out, "Write the markdown report here too");
  cmd->add_option("--plot", args.plot, "Write a PNG plot (mean error vs gap length; gnuplot)");
  cmd->add_option("--json", args.json, "Write the results as JSON");
  cmd->add_option("--gaps-csv", args.gaps_csv,
                  "Write one CSV row per simulated gap: where it was and each method's mean "
                  "error there");
  cmd->add_option("--units", args.units,
                  "Length unit of inputs that do not state one (CSV): mm, cm or m (default mm)");
  cmd->add_option("--rate", args.rate_hz,
                  "Frame rate in Hz of inputs that do not state one (CSV; default: 120 Hz "
                  "assumed, with a note)")
      ->check(CLI::PositiveNumber);
  cmd->add_flag("--no-timing", args.no_timing, "Leave wall times out (reproducible output)");
  cmd->add_flag("-q,--quiet", args.quiet, "No progress bar and no report on stdout");
  return cmd;
}

int run_evaluate_command(const EvaluateArgs& args) {
  app::EvaluationConfig config;
  config.repeats = args.repeats;
  config.seed = args.seed;
  config.gaps_per_trial = static_cast<std::size_t>(std::max(0L, args.gaps_per_trial));
  for (const Expected<void, Error>& parsed :
       {app::parse_gap_lengths(args.gaps, config.gaps),
        app::parse_marker_specs(args.markers, config.markers),
        app::parse_method_list(args.methods, config.methods)}) {
    if (!parsed) {
      std::fprintf(stderr, "markerfill evaluate: %s\n", parsed.error().message.c_str());
      return 2;
    }
  }
  std::vector<app::EvaluationTrial> trials;
  for (const std::string& path : args.inputs) {
    Expected<app::EvaluationInput, Error> input =
        app::read_evaluation_trial(path, args.units, args.rate_hz);
    if (!input) {
      std::fprintf(stderr, "markerfill evaluate: %s\n", input.error().message.c_str());
      return 1;
    }
    if (input->units_assumed) {
      std::fprintf(stderr, "markerfill evaluate: %s states no length unit; assuming mm\n",
                   path.c_str());
    }
    trials.push_back(std::move(input->trial));
  }

  Progress progress("evaluate",
                    static_cast<std::int64_t>(trials.size()) * std::max(0L, args.repeats));
  if (!args.quiet) {
    config.progress = [&progress](std::int64_t done, std::int64_t) { progress.update(done); };
  }
  const app::EvaluationReport report = app::run_evaluation(trials, config);
  progress.finish();
  const std::string markdown = app::markdown_report(report, !args.no_timing);
  if (!args.quiet) std::fputs(markdown.c_str(), stdout);
  for (const std::string& note : report.notes) {
    std::fprintf(stderr, "markerfill evaluate: %s\n", note.c_str());
  }
  const auto write_text = [](const std::string& path, const std::string& text) {
    std::ofstream file(path, std::ios::binary);
    file << text;
    return static_cast<bool>(file);
  };
  if (!args.out.empty() && !write_text(args.out, markdown)) {
    std::fprintf(stderr, "markerfill evaluate: cannot write %s\n", args.out.c_str());
    return 1;
  }
  if (!args.json.empty() && !write_text(args.json, app::json_report(report, !args.no_timing))) {
    std::fprintf(stderr, "markerfill evaluate: cannot write %s\n", args.json.c_str());
    return 1;
  }
  if (!args.gaps_csv.empty() && !write_text(args.gaps_csv, app::gaps_csv_report(report))) {
    std::fprintf(stderr, "markerfill evaluate: cannot write %s\n", args.gaps_csv.c_str());
    return 1;
  }
  if (!args.plot.empty()) {
    if (const auto problem = app::write_plot(report, args.plot); !problem) {
      std::fprintf(stderr, "markerfill evaluate: warning: %s\n", problem.error().message.c_str());
    }
  }
  return 0;
}

}  // namespace markerfill::clients
