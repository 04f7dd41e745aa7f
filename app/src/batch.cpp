#include "markerfill/app/batch.hpp"

#include <algorithm>
#include <atomic>
#include <cctype>
#include <chrono>
#include <cinttypes>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <fstream>
#include <iterator>
#include <mutex>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <thread>
#include <utility>

namespace markerfill::app {

namespace fs = std::filesystem;

namespace {

std::string lower(std::string text) {
  for (char& c : text) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return text;
}

std::string trim(const std::string& text) {
  const auto first = text.find_first_not_of(" \t\r\n");
  if (first == std::string::npos) return {};
  const auto last = text.find_last_not_of(" \t\r\n");
  return text.substr(first, last - first + 1);
}

// A whole decimal number (no sign, no spaces, no trailing text) that fits a long.
std::optional<long> parse_count(const std::string& text) {
  if (text.empty() || text.size() > 18) return std::nullopt;
  for (const char c : text) {
    if (std::isdigit(static_cast<unsigned char>(c)) == 0) return std::nullopt;
  }
  return std::stol(text);
}

bool is_trial_file(const fs::path& path) {
  const std::string extension = lower(path.extension().string());
  return extension == ".c3d" || extension == ".trc" || extension == ".csv" || extension == ".tsv";
}

BatchError usage(std::string message) {
  return BatchError{BatchError::Kind::usage, std::move(message)};
}
BatchError io(std::string message) {
  return BatchError{BatchError::Kind::io, std::move(message)};
}

// Writes `text` to a temporary file beside `path`, then renames it over `path`.
bool write_atomically(const fs::path& path, const std::string& text) {
  const fs::path partial = path.string() + ".partial";
  {
    std::ofstream out(partial, std::ios::binary | std::ios::trunc);
    out << text;
    out.flush();
    if (!out) {
      std::error_code ignored;
      fs::remove(partial, ignored);
      return false;
    }
  }
  std::error_code ec;
  fs::rename(partial, path, ec);
  if (ec) fs::remove(partial, ec);
  return !ec;
}

std::string read_whole(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return {};
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

fs::path record_path(const fs::path& output) {
  return output.parent_path() / ".markerfill-batch" / (output.filename().string() + ".fingerprint");
}

// Up to date: the output exists, is newer than the input, and was written with these options.
bool up_to_date(const std::string& input, const fs::path& output, const std::string& fingerprint) {
  std::error_code ec;
  const fs::file_time_type output_time = fs::last_write_time(output, ec);
  if (ec) return false;
  const fs::file_time_type input_time = fs::last_write_time(input, ec);
  if (ec || !(output_time > input_time)) return false;
  return trim(read_whole(record_path(output))) == fingerprint;
}

std::string number_text(double value) {
  char text[64];
  std::snprintf(text, sizeof text, "%.17g", value);
  return text;
}

void fill_one(const BatchRequest& request, const std::string& fingerprint, bool parallel,
              const FillFileEvents& events, BatchTrial& trial) {
  const auto start = std::chrono::steady_clock::now();
  if (up_to_date(trial.input, trial.output, fingerprint)) {
    trial.status = BatchTrial::Status::skipped;
    return;
  }
  FillFileRequest file;
  file.input = trial.input;
  file.output = trial.output;
  file.units = request.units;
  file.rate_hz = request.rate_hz;
  file.fill = request.fill;
  file.parallel = parallel;
  try {
    const Expected<FillFileSummary, FillFileError> filled = fill_file(file, events);
    if (!filled) {
      trial.status = BatchTrial::Status::failed;
      trial.error = filled.error().message;
    } else {
      trial.status = BatchTrial::Status::ok;
      trial.frames = filled->frames;
      trial.markers = filled->markers;
      trial.samples_filled = filled->report.filled_samples;
      trial.samples_unfillable = filled->report.unfillable_samples;
      trial.samples_left_missing = filled->gap_policy.total();
      const fs::path record = record_path(trial.output);
      std::error_code ec;
      fs::create_directories(record.parent_path(), ec);
      if (ec || !write_atomically(record, fingerprint + "\n")) {
        trial.status = BatchTrial::Status::failed;
        trial.error = "cannot write " + record.string() + " (the output is kept)";
      }
    }
  } catch (const std::exception& error) {
    trial.status = BatchTrial::Status::failed;
    trial.error = trial.input + ": " + error.what();
  }
  trial.wall_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

nlohmann::json report_json(const BatchRequest& request, const BatchSummary& summary) {
  nlohmann::json trials = nlohmann::json::array();
  for (const BatchTrial& trial : summary.trials) {
    nlohmann::json item = {{"input", trial.input},
                           {"output", trial.output},
                           {"status", status_name(trial.status)},
                           {"frames", trial.frames},
                           {"markers", trial.markers},
                           {"samples_filled", trial.samples_filled},
                           {"samples_unfillable", trial.samples_unfillable},
                           {"samples_left_missing", trial.samples_left_missing},
                           {"wall_time_s", trial.wall_time_s}};
    if (trial.status == BatchTrial::Status::failed) item["error"] = trial.error;
    trials.push_back(std::move(item));
  }
  return {{"version", 1},
          {"manifest", request.manifest},
          {"out_dir", request.out_dir},
          {"shard", {{"index", request.shard.index}, {"count", request.shard.count}}},
          {"manifest_trials", summary.manifest_trials},
          {"jobs", summary.jobs},
          {"fingerprint", summary.fingerprint},
          {"ok", summary.count(BatchTrial::Status::ok)},
          {"failed", summary.count(BatchTrial::Status::failed)},
          {"skipped", summary.count(BatchTrial::Status::skipped)},
          {"wall_time_s", summary.wall_time_s},
          {"trials", std::move(trials)}};
}

}  // namespace

Expected<std::vector<std::string>, Error> read_manifest(const fs::path& manifest) {
  std::error_code ec;
  std::set<std::string> trials;
  if (fs::is_directory(manifest, ec)) {
    for (fs::directory_iterator it(manifest, ec), end; !ec && it != end; it.increment(ec)) {
      if (it->is_regular_file(ec) && is_trial_file(it->path())) {
        trials.insert(it->path().lexically_normal().string());
      }
    }
    if (ec) return Error{"cannot list " + manifest.string() + ": " + ec.message()};
    return std::vector<std::string>(trials.begin(), trials.end());
  }
  std::ifstream in(manifest);
  if (!in) return Error{"cannot read manifest " + manifest.string()};
  const fs::path base = manifest.parent_path();
  std::string line;
  while (std::getline(in, line)) {
    const std::string entry = trim(line);
    if (entry.empty() || entry.front() == '#') continue;
    const fs::path path(entry);
    trials.insert((path.is_absolute() ? path : base / path).lexically_normal().string());
  }
  if (in.bad()) return Error{"cannot read manifest " + manifest.string()};
  return std::vector<std::string>(trials.begin(), trials.end());
}

Expected<Shard, Error> parse_shard(const std::string& text) {
  const auto slash = text.find('/');
  const std::optional<long> index =
      slash == std::string::npos ? std::nullopt : parse_count(text.substr(0, slash));
  const std::optional<long> count =
      slash == std::string::npos ? std::nullopt : parse_count(text.substr(slash + 1));
  if (!index || !count || *count < 1 || *index >= *count) {
    return Error{"--shard must be I/N with 0 <= I < N (0-based), not '" + text + "'"};
  }
  return Shard{*index, *count};
}

EnvLookup process_env() {
  return [](const std::string& name) -> std::optional<std::string> {
    const char* value = std::getenv(name.c_str());  // NOLINT(concurrency-mt-unsafe)
    if (value == nullptr) return std::nullopt;
    return std::string(value);
  };
}

Expected<std::optional<Shard>, Error> shard_from_env(const EnvLookup& getenv) {
  const auto number = [&getenv](const std::string& name) -> Expected<std::optional<long>, Error> {
    const std::optional<std::string> value = getenv(name);
    if (!value) return std::optional<long>{};
    const std::optional<long> parsed = parse_count(trim(*value));
    if (!parsed) return Error{name + " must be a whole number >= 0, not '" + *value + "'"};
    return std::optional<long>{*parsed};
  };
  const Expected<std::optional<long>, Error> slurm_id = number("SLURM_ARRAY_TASK_ID");
  if (!slurm_id) return slurm_id.error();
  if (*slurm_id) {
    const Expected<std::optional<long>, Error> slurm_count = number("SLURM_ARRAY_TASK_COUNT");
    const Expected<std::optional<long>, Error> slurm_min = number("SLURM_ARRAY_TASK_MIN");
    const Expected<std::optional<long>, Error> slurm_step = number("SLURM_ARRAY_TASK_STEP");
    if (!slurm_count) return slurm_count.error();
    if (!slurm_min) return slurm_min.error();
    if (!slurm_step) return slurm_step.error();
    if (!*slurm_count || **slurm_count < 1) {
      return Error{"SLURM_ARRAY_TASK_ID is set without a SLURM_ARRAY_TASK_COUNT >= 1"};
    }
    const long min = slurm_min->value_or(0);
    const long step = slurm_step->value_or(1);
    const long id = **slurm_id;
    if (step < 1 || id < min || (id - min) % step != 0 || (id - min) / step >= **slurm_count) {
      return Error{"SLURM_ARRAY_TASK_ID " + std::to_string(id) +
                   " is not one of SLURM_ARRAY_TASK_COUNT tasks from SLURM_ARRAY_TASK_MIN " +
                   std::to_string(min) + " by SLURM_ARRAY_TASK_STEP " + std::to_string(step)};
    }
    return std::optional<Shard>{Shard{(id - min) / step, **slurm_count}};
  }
  const Expected<std::optional<long>, Error> k8s_index = number("JOB_COMPLETION_INDEX");
  if (!k8s_index) return k8s_index.error();
  if (!*k8s_index) return std::optional<Shard>{};
  const Expected<std::optional<long>, Error> k8s_count = number("MARKERFILL_SHARD_COUNT");
  if (!k8s_count) return k8s_count.error();
  if (!*k8s_count || **k8s_count < 1 || **k8s_index >= **k8s_count) {
    return Error{
        "JOB_COMPLETION_INDEX is set: MARKERFILL_SHARD_COUNT must be the Job's "
        "completions (> the index)"};
  }
  return std::optional<Shard>{Shard{**k8s_index, **k8s_count}};
}

std::vector<std::string> shard_slice(const std::vector<std::string>& trials, const Shard& shard) {
  std::vector<std::string> slice;
  if (shard.count < 1 || shard.index < 0) return slice;
  const auto count = static_cast<std::size_t>(shard.count);
  for (auto k = static_cast<std::size_t>(shard.index); k < trials.size(); k += count) {
    slice.push_back(trials[k]);
  }
  return slice;
}

const char* status_name(BatchTrial::Status status) {
  switch (status) {
    case BatchTrial::Status::ok:
      return "ok";
    case BatchTrial::Status::skipped:
      return "skipped";
    case BatchTrial::Status::failed:
      break;
  }
  return "failed";
}

std::int64_t BatchSummary::count(BatchTrial::Status status) const {
  return std::count_if(trials.begin(), trials.end(),
                       [status](const BatchTrial& trial) { return trial.status == status; });
}

fs::path batch_output_path(const std::string& input, const std::string& out_dir,
                           const std::string& out_ext) {
  const fs::path path(input);
  std::string name = path.stem().string();
  if (out_ext.empty()) {
    name += path.extension().string();
  } else {
    if (out_ext.front() != '.') name += '.';
    name += out_ext;
  }
  return fs::path(out_dir) / name;
}

std::string batch_fingerprint(const BatchRequest& request) {
  const FillRequest& fill = request.fill;
  std::ostringstream text;
  text << "markerfill-batch 1\nmethod=" << fill.method
       << "\nlag=" << (fill.lag_frames ? std::to_string(*fill.lag_frames) : "-")
       << "\nwarmup=" << (fill.warmup_frames ? std::to_string(*fill.warmup_frames) : "-")
       << "\ntol=" << (fill.tol ? number_text(*fill.tol) : "-")
       << "\nrank=" << (fill.rank ? std::to_string(*fill.rank) : "-")
       << "\nsigma_r=" << number_text(fill.sigma_r) << "\ntraining=" << fill.training
       << "\nprocess_noise=" << fill.process_noise << "\nmodel_estimate=" << fill.model_estimate
       << "\nno_refit=" << fill.no_refit
       << "\nmax_gap_s=" << (fill.max_gap_s ? number_text(*fill.max_gap_s) : "-")
       << "\nedges=" << fill.edges.value_or("-") << "\nunits=" << request.units
       << "\nrate=" << (request.rate_hz ? number_text(*request.rate_hz) : "-")
       << "\nschedule=" << (fill.model_schedule.empty() ? "-" : read_whole(fill.model_schedule))
       << "\n";
  // FNV-1a, 64 bits: stable across hosts and builds, unlike std::hash.
  std::uint64_t hash = 14695981039346656037ULL;
  for (const char c : text.str()) {
    hash ^= static_cast<unsigned char>(c);
    hash *= 1099511628211ULL;
  }
  char digest[17];
  std::snprintf(digest, sizeof digest, "%016" PRIx64, hash);
  return digest;
}

Expected<BatchSummary, BatchError> fill_batch(const BatchRequest& request,
                                              const BatchEvents& events) {
  const auto start = std::chrono::steady_clock::now();
  if (const Expected<FillPlan, Error> plan = request.fill.validate(); !plan) {
    return usage(plan.error().message);
  }
  if (request.jobs < 0) return usage("--jobs must be >= 0 (0: the core count)");
  if (request.shard.count < 1 || request.shard.index < 0 ||
      request.shard.index >= request.shard.count) {
    return usage("the shard index must be in 0..N-1");
  }
  if (request.out_dir.empty()) return usage("--batch needs --out-dir DIR");
  std::error_code ec;
  if (fs::is_directory(request.manifest, ec) &&
      fs::equivalent(request.manifest, request.out_dir, ec)) {
    return usage("--out-dir must not be the manifest folder (outputs would become inputs)");
  }
  Expected<std::vector<std::string>, Error> manifest = read_manifest(request.manifest);
  if (!manifest) return io(manifest.error().message);

  // Outputs are named by stem: two inputs of one name would overwrite each other.
  std::map<std::string, std::string> owners;
  for (const std::string& input : *manifest) {
    const std::string output = batch_output_path(input, request.out_dir, request.out_ext).string();
    const auto [it, inserted] = owners.emplace(output, input);
    if (!inserted) {
      return usage(input + " and " + it->second + " would both be written to " + output);
    }
  }
  fs::create_directories(request.out_dir, ec);
  if (ec) return io("cannot create " + request.out_dir + ": " + ec.message());

  BatchSummary summary;
  summary.manifest_trials = static_cast<std::int64_t>(manifest->size());
  summary.fingerprint = batch_fingerprint(request);
  for (const std::string& input : shard_slice(*manifest, request.shard)) {
    BatchTrial trial;
    trial.input = input;
    trial.output = batch_output_path(input, request.out_dir, request.out_ext).string();
    summary.trials.push_back(std::move(trial));
  }
  const long cores = std::max(1L, static_cast<long>(std::thread::hardware_concurrency()));
  const long wanted = request.jobs > 0 ? request.jobs : cores;
  summary.jobs = std::max(1L, std::min(wanted, static_cast<long>(summary.trials.size())));
  // One trial at a time may use every core; several at once get one thread each.
  const bool parallel = summary.jobs == 1;

  std::mutex event_mutex;
  std::atomic<std::size_t> next{0};
  std::int64_t done = 0;
  const auto total = static_cast<std::int64_t>(summary.trials.size());
  const auto worker = [&]() {
    for (std::size_t k = next++; k < summary.trials.size(); k = next++) {
      BatchTrial& trial = summary.trials[k];
      FillFileEvents file_events;
      if (events.warning) {
        file_events.warning = [&event_mutex, &events, &trial](const std::string& line) {
          const std::lock_guard<std::mutex> lock(event_mutex);
          events.warning(line.rfind(trial.input, 0) == 0 ? line : trial.input + ": " + line);
        };
      }
      fill_one(request, summary.fingerprint, parallel, file_events, trial);
      const std::lock_guard<std::mutex> lock(event_mutex);
      ++done;
      if (events.finished) events.finished(trial, done, total);
    }
  };
  std::vector<std::thread> threads;
  for (long j = 1; j < summary.jobs; ++j) {
    try {
      threads.emplace_back(worker);
    } catch (const std::exception&) {
      break;  // fewer workers: the ones running take the remaining trials
    }
  }
  worker();
  for (std::thread& thread : threads) thread.join();

  summary.wall_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const std::string name = request.shard.count > 1
                               ? "markerfill-batch.shard-" + std::to_string(request.shard.index) +
                                     "-of-" + std::to_string(request.shard.count) + ".json"
                               : std::string("markerfill-batch.json");
  summary.report_path = (fs::path(request.out_dir) / name).string();
  if (!write_atomically(summary.report_path, report_json(request, summary).dump(2) + "\n")) {
    return io("cannot write the report " + summary.report_path);
  }
  return summary;
}

std::string batch_table(const BatchSummary& summary) {
  std::string table;
  char row[512];
  std::snprintf(row, sizeof row, "%-8s %8s %7s %9s %10s %8s %8s  %s\n", "status", "frames",
                "markers", "filled", "unfillable", "missing", "time s", "input");
  table += row;
  for (const BatchTrial& trial : summary.trials) {
    std::snprintf(
        row, sizeof row, "%-8s %8lld %7lld %9lld %10lld %8lld %8.2f  %s\n",
        status_name(trial.status), static_cast<long long>(trial.frames),
        static_cast<long long>(trial.markers), static_cast<long long>(trial.samples_filled),
        static_cast<long long>(trial.samples_unfillable),
        static_cast<long long>(trial.samples_left_missing), trial.wall_time_s, trial.input.c_str());
    table += row;
    if (trial.status == BatchTrial::Status::failed) table += "         " + trial.error + "\n";
  }
  std::snprintf(row, sizeof row,
                "%lld trials: %lld ok, %lld skipped, %lld failed, %ld jobs, %.2f s, report %s\n",
                static_cast<long long>(summary.trials.size()),
                static_cast<long long>(summary.count(BatchTrial::Status::ok)),
                static_cast<long long>(summary.count(BatchTrial::Status::skipped)),
                static_cast<long long>(summary.count(BatchTrial::Status::failed)), summary.jobs,
                summary.wall_time_s, summary.report_path.c_str());
  table += row;
  return table;
}

}  // namespace markerfill::app
