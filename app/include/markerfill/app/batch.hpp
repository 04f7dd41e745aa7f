#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "markerfill/app/fill.hpp"
#include "markerfill/common/expected.hpp"

namespace markerfill::app {

// --- many trials (`markerfill fill --batch MANIFEST --out-dir DIR`) ----------------------------

// The trials of a manifest: a text file with one input path per line (blank lines and lines
// starting with '#' skipped; relative paths are taken from the manifest's folder), or a folder
// (its .c3d/.trc/.csv/.tsv files, not its subfolders). Sorted by path, duplicates dropped.
[[nodiscard]] Expected<std::vector<std::string>, Error> read_manifest(
    const std::filesystem::path& manifest);

// One of N interleaved slices of the sorted manifest: trial k belongs to shard k % count.
// `index` is 0-based (0 <= index < count), as Kubernetes' JOB_COMPLETION_INDEX.
struct Shard {
  long index = 0;
  long count = 1;
};

// "I/N" with 0 <= I < N; the error is one line (a usage error).
[[nodiscard]] Expected<Shard, Error> parse_shard(const std::string& text);

// The shard from the environment, when no --shard is given: a Slurm array task
// (SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN, divided by SLURM_ARRAY_TASK_STEP when set, of
// SLURM_ARRAY_TASK_COUNT) or a Kubernetes Indexed Job (JOB_COMPLETION_INDEX of
// MARKERFILL_SHARD_COUNT, which Kubernetes does not export: the Job sets it to its
// completions). Slurm wins when both are set. None of them set: nullopt; a partial or
// inconsistent set is an error. `getenv` is the lookup (tests pass their own).
using EnvLookup = std::function<std::optional<std::string>(const std::string& name)>;
[[nodiscard]] Expected<std::optional<Shard>, Error> shard_from_env(const EnvLookup& getenv);
// The process environment.
[[nodiscard]] EnvLookup process_env();

// The trials of one shard, in manifest order.
[[nodiscard]] std::vector<std::string> shard_slice(const std::vector<std::string>& trials,
                                                   const Shard& shard);

struct BatchRequest {
  std::string manifest;
  std::string out_dir;
  std::string out_ext;  // ".c3d" / "c3d"; empty: the input's extension
  long jobs = 0;        // trials filled at once; 0 = the core count
  Shard shard;          // the slice of the manifest this run fills
  std::string units;    // as FillFileRequest, for every trial
  std::optional<double> rate_hz;
  FillRequest fill;  // the fill options of every trial
};

struct BatchTrial {
  enum class Status { ok, failed, skipped };
  std::string input;
  std::string output;
  Status status = Status::failed;
  std::int64_t frames = 0;
  std::int64_t markers = 0;
  std::int64_t samples_filled = 0;
  std::int64_t samples_unfillable = 0;
  std::int64_t samples_left_missing = 0;  // by the gap policy (offline)
  double wall_time_s = 0.0;
  std::string error;  // one line, when failed
};

[[nodiscard]] const char* status_name(BatchTrial::Status status);

struct BatchSummary {
  std::vector<BatchTrial> trials;  // this shard's, in manifest order
  std::int64_t manifest_trials = 0;
  long jobs = 1;            // workers used
  std::string fingerprint;  // of the options that shape the outputs
  std::string report_path;  // the JSON report written
  double wall_time_s = 0.0;
  [[nodiscard]] std::int64_t count(BatchTrial::Status status) const;
};

// Why a batch did not run: `usage` (exit 2) or `io` (the manifest or DIR, exit 1).
using BatchError = FillFileError;

// Called one at a time (the batch serialises them), from the worker threads.
struct BatchEvents {
  std::function<void(const BatchTrial& trial, std::int64_t done, std::int64_t total)> finished;
  std::function<void(const std::string& line)> warning;  // a trial's warning, naming its input
};

// The output path of `input` in `out_dir`: the input's stem and `out_ext` (or the input's
// extension when empty).
[[nodiscard]] std::filesystem::path batch_output_path(const std::string& input,
                                                      const std::string& out_dir,
                                                      const std::string& out_ext);

// A hex digest of the options that shape an output (the fill request, units, rate, the
// model schedule file's bytes), the same for the same options on any host.
[[nodiscard]] std::string batch_fingerprint(const BatchRequest& request);

// Fills this shard's trials with a pool of `jobs` workers (each trial's own fill on one thread
// when jobs > 1, so the cores are not oversubscribed; the memory cap applies per trial). A
// trial is skipped when its output exists, is newer than its input, and its record in
// DIR/.markerfill-batch/ holds the same fingerprint; each output is written to a temporary
// file and renamed, and its record only after it. A failed trial never stops the others.
// Writes the JSON report (DIR/markerfill-batch.json; with N > 1 shards
// DIR/markerfill-batch.shard-I-of-N.json, so shards sharing DIR never write the same file).
[[nodiscard]] Expected<BatchSummary, BatchError> fill_batch(const BatchRequest& request,
                                                            const BatchEvents& events);

// The summary table: one row per trial, then the totals.
[[nodiscard]] std::string batch_table(const BatchSummary& summary);

}  // namespace markerfill::app
