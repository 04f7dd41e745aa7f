// fill_batch: the manifest, the shard slices, the Slurm / Kubernetes environment, and batches
// over bundled recordings (a corrupt trial, rerun skips, touched inputs, changed options).
#include "markerfill/app/batch.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

namespace markerfill::app {
namespace {

namespace fs = std::filesystem;

const fs::path data_dir(MARKERFILL_TEST_DATA_DIR);
const std::vector<std::string> bundled = {
    "c3dorg-sample01_Eb015pi.c3d", "codamotion_ADemo1_integer.c3d", "c3dorg-sample03_gait-raw.c3d"};

std::string read_text(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// A fresh folder per test.
fs::path scratch(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() /
                       ("markerfill_batch_test_" + name + "_" +
                        std::to_string(::testing::UnitTest::GetInstance()->random_seed()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

EnvLookup env_of(const std::map<std::string, std::string>& values) {
  return [values](const std::string& name) -> std::optional<std::string> {
    const auto it = values.find(name);
    if (it == values.end()) return std::nullopt;
    return it->second;
  };
}

// Every trial of a manifest of 0..20 entries is in exactly one of the N slices, N = 1..7, and
// the slices are interleaved (sizes differ by at most one).
TEST(BatchShard, EveryTrialExactlyOnceOverAllShards) {
  for (int size = 0; size <= 20; ++size) {
    std::vector<std::string> trials;
    for (int k = 0; k < size; ++k) trials.push_back("trial" + std::to_string(100 + k) + ".c3d");
    for (long count = 1; count <= 7; ++count) {
      std::map<std::string, int> seen;
      std::size_t smallest = trials.size() + 1;
      std::size_t largest = 0;
      for (long index = 0; index < count; ++index) {
        const Expected<Shard, Error> shard =
            parse_shard(std::to_string(index) + "/" + std::to_string(count));
        ASSERT_TRUE(shard.ok());
        const std::vector<std::string> slice = shard_slice(trials, *shard);
        smallest = std::min(smallest, slice.size());
        largest = std::max(largest, slice.size());
        for (const std::string& trial : slice) ++seen[trial];
      }
      EXPECT_EQ(seen.size(), trials.size()) << size << " trials, " << count << " shards";
      for (const auto& [trial, times] : seen) EXPECT_EQ(times, 1) << trial;
      EXPECT_LE(largest - std::min(smallest, largest), 1U);
    }
  }
}

TEST(BatchShard, ParsesZeroBasedIOverN) {
  const Expected<Shard, Error> shard = parse_shard("2/5");
  ASSERT_TRUE(shard.ok());
  EXPECT_EQ(shard->index, 2);
  EXPECT_EQ(shard->count, 5);
  for (const char* bad : {"5/5", "1/0", "-1/3", "1", "a/3", "1/3x", "", "/3", "1/"}) {
    EXPECT_FALSE(parse_shard(bad).ok()) << bad;
  }
}

TEST(BatchShard, SlurmArrayFromItsOffset) {
  // `--array=5-7`: ids 5, 6, 7 are shards 0, 1, 2 of 3.
  for (long id = 5; id <= 7; ++id) {
    const Expected<std::optional<Shard>, Error> shard =
        shard_from_env(env_of({{"SLURM_ARRAY_TASK_ID", std::to_string(id)},
                               {"SLURM_ARRAY_TASK_MIN", "5"},
                               {"SLURM_ARRAY_TASK_MAX", "7"},
                               {"SLURM_ARRAY_TASK_COUNT", "3"}}));
    ASSERT_TRUE(shard.ok()) << shard.error().message;
    ASSERT_TRUE(shard->has_value());
    EXPECT_EQ((*shard)->index, id - 5);
    EXPECT_EQ((*shard)->count, 3);
  }
  // `--array=1-9:4`: ids 1, 5, 9.
  const Expected<std::optional<Shard>, Error> stepped =
      shard_from_env(env_of({{"SLURM_ARRAY_TASK_ID", "9"},
                             {"SLURM_ARRAY_TASK_MIN", "1"},
                             {"SLURM_ARRAY_TASK_STEP", "4"},
                             {"SLURM_ARRAY_TASK_COUNT", "3"}}));
  ASSERT_TRUE(stepped.ok());
  EXPECT_EQ((*stepped)->index, 2);
  // Slurm wins over Kubernetes.
  const Expected<std::optional<Shard>, Error> both =
      shard_from_env(env_of({{"SLURM_ARRAY_TASK_ID", "0"},
                             {"SLURM_ARRAY_TASK_COUNT", "2"},
                             {"JOB_COMPLETION_INDEX", "3"},
                             {"MARKERFILL_SHARD_COUNT", "4"}}));
  ASSERT_TRUE(both.ok());
  EXPECT_EQ((*both)->count, 2);
}

TEST(BatchShard, SlurmInconsistentIsAnError) {
  EXPECT_FALSE(shard_from_env(env_of({{"SLURM_ARRAY_TASK_ID", "3"}})).ok());
  EXPECT_FALSE(
      shard_from_env(env_of({{"SLURM_ARRAY_TASK_ID", "3"}, {"SLURM_ARRAY_TASK_COUNT", "3"}})).ok());
  EXPECT_FALSE(shard_from_env(env_of({{"SLURM_ARRAY_TASK_ID", "2"},
                                      {"SLURM_ARRAY_TASK_MIN", "5"},
                                      {"SLURM_ARRAY_TASK_COUNT", "3"}}))
                   .ok());
  EXPECT_FALSE(shard_from_env(env_of({{"SLURM_ARRAY_TASK_ID", "x"}})).ok());
}

TEST(BatchShard, KubernetesIndexedJob) {
  const Expected<std::optional<Shard>, Error> shard =
      shard_from_env(env_of({{"JOB_COMPLETION_INDEX", "3"}, {"MARKERFILL_SHARD_COUNT", "4"}}));
  ASSERT_TRUE(shard.ok());
  EXPECT_EQ((*shard)->index, 3);
  EXPECT_EQ((*shard)->count, 4);
  EXPECT_FALSE(shard_from_env(env_of({{"JOB_COMPLETION_INDEX", "3"}})).ok());
  EXPECT_FALSE(
      shard_from_env(env_of({{"JOB_COMPLETION_INDEX", "4"}, {"MARKERFILL_SHARD_COUNT", "4"}}))
          .ok());
  const Expected<std::optional<Shard>, Error> none = shard_from_env(env_of({}));
  ASSERT_TRUE(none.ok());
  EXPECT_FALSE(none->has_value());
}

TEST(BatchManifest, LinesAndFolders) {
  const fs::path dir = scratch("manifest");
  fs::create_directories(dir / "trials" / "sub");
  for (const char* name : {"b.c3d", "a.TRC", "c.csv", "notes.txt"}) {
    std::ofstream(dir / "trials" / name) << "x";
  }
  std::ofstream(dir / "trials" / "sub" / "d.c3d") << "x";
  const Expected<std::vector<std::string>, Error> folder = read_manifest(dir / "trials");
  ASSERT_TRUE(folder.ok());
  const std::vector<std::string> expected_folder = {(dir / "trials" / "a.TRC").string(),
                                                    (dir / "trials" / "b.c3d").string(),
                                                    (dir / "trials" / "c.csv").string()};
  EXPECT_EQ(*folder, expected_folder);

  std::ofstream(dir / "list.txt") << "# archive\n\ntrials/b.c3d\r\n  trials/a.TRC  \n"
                                  << (dir / "trials" / "b.c3d").string() << "\n/abs/z.c3d\n";
  const Expected<std::vector<std::string>, Error> lines = read_manifest(dir / "list.txt");
  ASSERT_TRUE(lines.ok());
  const std::vector<std::string> expected_lines = {
      "/abs/z.c3d", (dir / "trials" / "a.TRC").string(), (dir / "trials" / "b.c3d").string()};
  EXPECT_EQ(*lines, expected_lines);
  EXPECT_FALSE(read_manifest(dir / "missing.txt").ok());
  fs::remove_all(dir);
}

struct BatchFixture {
  fs::path dir;
  fs::path inputs;
  fs::path out;
  BatchRequest request;
};

// The bundled trials and a corrupt one, copied (their times are the test's to change).
BatchFixture make_batch(const std::string& name, bool corrupt) {
  BatchFixture batch;
  batch.dir = scratch(name);
  batch.inputs = batch.dir / "in";
  batch.out = batch.dir / "out";
  fs::create_directories(batch.inputs);
  std::ofstream manifest(batch.dir / "manifest.txt");
  for (const std::string& file : bundled) {
    fs::copy_file(data_dir / file, batch.inputs / file);
    manifest << "in/" << file << "\n";
  }
  if (corrupt) {
    std::ofstream(batch.inputs / "broken.c3d", std::ios::binary) << "this is not a C3D file";
    manifest << "in/broken.c3d\n";
  }
  batch.request.manifest = (batch.dir / "manifest.txt").string();
  batch.request.out_dir = batch.out.string();
  batch.request.jobs = 2;
  return batch;
}

std::map<std::string, BatchTrial::Status> statuses(const BatchSummary& summary) {
  std::map<std::string, BatchTrial::Status> out;
  for (const BatchTrial& trial : summary.trials) {
    out[fs::path(trial.input).filename().string()] = trial.status;
  }
  return out;
}

TEST(Batch, CorruptTrialFailsAloneAndTheReportSaysWhy) {
  BatchFixture batch = make_batch("corrupt", true);
  std::int64_t finished = 0;
  BatchEvents events;
  events.finished = [&finished](const BatchTrial&, std::int64_t done, std::int64_t total) {
    ++finished;
    EXPECT_EQ(done, finished);
    EXPECT_EQ(total, 4);
  };
  const Expected<BatchSummary, BatchError> summary = fill_batch(batch.request, events);
  ASSERT_TRUE(summary.ok()) << summary.error().message;
  EXPECT_EQ(finished, 4);
  EXPECT_EQ(summary->jobs, 2);
  EXPECT_EQ(summary->count(BatchTrial::Status::ok), 3);
  EXPECT_EQ(summary->count(BatchTrial::Status::failed), 1);
  for (const std::string& file : bundled) EXPECT_TRUE(fs::exists(batch.out / file)) << file;
  EXPECT_FALSE(fs::exists(batch.out / "broken.c3d"));
  for (const fs::directory_entry& entry : fs::directory_iterator(batch.out)) {
    EXPECT_EQ(entry.path().string().find(".partial"), std::string::npos) << entry.path();
  }

  const nlohmann::json report =
      nlohmann::json::parse(read_text(batch.out / "markerfill-batch.json"));
  EXPECT_EQ(report["failed"], 1);
  EXPECT_EQ(report["ok"], 3);
  ASSERT_EQ(report["trials"].size(), 4U);
  for (const nlohmann::json& trial : report["trials"]) {
    const std::string input = trial["input"];
    if (input.find("broken") != std::string::npos) {
      EXPECT_EQ(trial["status"], "failed");
      const std::string error = trial["error"];
      EXPECT_NE(error.find("broken.c3d"), std::string::npos) << error;
    } else {
      EXPECT_EQ(trial["status"], "ok");
      EXPECT_GT(trial["frames"].get<std::int64_t>(), 0);
      EXPECT_GT(trial["markers"].get<std::int64_t>(), 0);
      EXPECT_GE(trial["samples_filled"].get<std::int64_t>(), 0);
      EXPECT_TRUE(trial.contains("samples_unfillable"));
      EXPECT_TRUE(trial.contains("samples_left_missing"));
      EXPECT_GT(trial["wall_time_s"].get<double>(), 0.0);
      EXPECT_FALSE(trial.contains("error"));
    }
  }
  EXPECT_NE(batch_table(*summary).find("3 ok, 0 skipped, 1 failed"), std::string::npos)
      << batch_table(*summary);
  fs::remove_all(batch.dir);
}

// Same bytes as the one-by-one fill (which runs its parts on threads), from each trial's
// single-threaded fill in the pool.
TEST(Batch, SameBytesAsOneByOneFill) {
  BatchFixture batch = make_batch("bytes", false);
  fs::create_directories(batch.dir / "single");
  ASSERT_TRUE(fill_batch(batch.request, {}).ok());
  for (const std::string& file : bundled) {
    FillFileRequest single;
    single.input = (batch.inputs / file).string();
    single.output = (batch.dir / "single" / file).string();  // a TRC header names its file
    ASSERT_TRUE(fill_file(single, {}).ok());
    EXPECT_TRUE(read_text(single.output) == read_text(batch.out / file)) << file;
  }
  fs::remove_all(batch.dir);
}

// The shared recordings (skipped when absent): the pool of 2 gives the bytes of one-by-one fills.
TEST(Batch, SharedRecordingsSameBytesAsOneByOne) {
  const fs::path shared(MARKERFILL_SHARED_DATA_DIR);
  if (!fs::is_directory(shared)) GTEST_SKIP() << shared << " is absent";
  const fs::path dir = scratch("shared");
  BatchRequest request;
  request.manifest = shared.string();
  request.out_dir = (dir / "out").string();
  request.jobs = 2;
  request.rate_hz = 100.0;  // the CSV files state none
  fs::create_directories(dir / "single");
  const Expected<BatchSummary, BatchError> summary = fill_batch(request, {});
  ASSERT_TRUE(summary.ok()) << summary.error().message;
  ASSERT_GT(summary->trials.size(), 10U);
  for (const BatchTrial& trial : summary->trials) {
    ASSERT_EQ(trial.status, BatchTrial::Status::ok) << trial.input << ": " << trial.error;
    FillFileRequest single;
    single.input = trial.input;
    // The same file name: a TRC header names its file.
    single.output = (dir / "single" / fs::path(trial.output).filename()).string();
    single.rate_hz = 100.0;
    ASSERT_TRUE(fill_file(single, {}).ok()) << trial.input;
    EXPECT_TRUE(read_text(single.output) == read_text(trial.output)) << trial.input;
    fs::remove(single.output);
  }
  fs::remove_all(dir);
}

TEST(Batch, RerunSkipsTouchedInputRefillsChangedOptionsRefillAll) {
  BatchFixture batch = make_batch("rerun", true);
  ASSERT_TRUE(fill_batch(batch.request, {}).ok());

  Expected<BatchSummary, BatchError> rerun = fill_batch(batch.request, {});
  ASSERT_TRUE(rerun.ok());
  std::map<std::string, BatchTrial::Status> status = statuses(*rerun);
  for (const std::string& file : bundled) EXPECT_EQ(status[file], BatchTrial::Status::skipped);
  EXPECT_EQ(status["broken.c3d"], BatchTrial::Status::failed);  // failures are retried

  // A touched input (newer than its output) is filled again, alone.
  const fs::path touched = batch.inputs / bundled[1];
  fs::last_write_time(touched,
                      fs::last_write_time(batch.out / bundled[1]) + std::chrono::seconds(5));
  rerun = fill_batch(batch.request, {});
  ASSERT_TRUE(rerun.ok());
  status = statuses(*rerun);
  EXPECT_EQ(status[bundled[0]], BatchTrial::Status::skipped);
  EXPECT_EQ(status[bundled[1]], BatchTrial::Status::ok);
  EXPECT_EQ(status[bundled[2]], BatchTrial::Status::skipped);

  // An output with no record of its options (a run killed between the output and its record)
  // is not trusted.
  fs::remove(batch.out / ".markerfill-batch" / (bundled[2] + ".fingerprint"));
  rerun = fill_batch(batch.request, {});
  ASSERT_TRUE(rerun.ok());
  status = statuses(*rerun);
  EXPECT_EQ(status[bundled[0]], BatchTrial::Status::skipped);
  EXPECT_EQ(status[bundled[2]], BatchTrial::Status::ok);

  // Other options: every trial again.
  const std::string before = batch_fingerprint(batch.request);
  batch.request.fill.sigma_r = 2e-3;
  EXPECT_NE(batch_fingerprint(batch.request), before);
  rerun = fill_batch(batch.request, {});
  ASSERT_TRUE(rerun.ok());
  EXPECT_EQ(rerun->count(BatchTrial::Status::ok), 3);
  EXPECT_EQ(rerun->count(BatchTrial::Status::skipped), 0);
  // Options that do not shape the output keep the fingerprint.
  BatchRequest same = batch.request;
  same.jobs = 1;
  same.fill.max_memory_gib = 1.0;
  EXPECT_EQ(batch_fingerprint(same), batch_fingerprint(batch.request));
  fs::remove_all(batch.dir);
}

// The shards of one manifest, run one after the other into one folder, fill each trial once and
// write one report each.
TEST(Batch, ShardsFillEachTrialOnce) {
  BatchFixture batch = make_batch("shards", false);
  std::multiset<std::string> filled;
  for (long index = 0; index < 2; ++index) {
    batch.request.shard = Shard{index, 2};
    const Expected<BatchSummary, BatchError> summary = fill_batch(batch.request, {});
    ASSERT_TRUE(summary.ok());
    EXPECT_EQ(summary->manifest_trials, 3);
    for (const BatchTrial& trial : summary->trials) {
      EXPECT_EQ(trial.status, BatchTrial::Status::ok);
      filled.insert(fs::path(trial.input).filename().string());
    }
    EXPECT_TRUE(
        fs::exists(batch.out / ("markerfill-batch.shard-" + std::to_string(index) + "-of-2.json")));
  }
  EXPECT_EQ(filled, std::multiset<std::string>(bundled.begin(), bundled.end()));
  fs::remove_all(batch.dir);
}

TEST(Batch, UsageErrors) {
  BatchFixture batch = make_batch("usage", false);
  // Two inputs of one stem would write one output.
  fs::create_directories(batch.inputs / "again");
  fs::copy_file(data_dir / bundled[0], batch.inputs / "again" / bundled[0]);
  std::ofstream(batch.dir / "manifest.txt", std::ios::app) << "in/again/" << bundled[0] << "\n";
  Expected<BatchSummary, BatchError> summary = fill_batch(batch.request, {});
  ASSERT_FALSE(summary.ok());
  EXPECT_EQ(summary.error().kind, BatchError::Kind::usage);
  EXPECT_NE(summary.error().message.find("would both be written"), std::string::npos);

  BatchRequest bad = batch.request;
  bad.fill.training = "nope";
  summary = fill_batch(bad, {});
  ASSERT_FALSE(summary.ok());
  EXPECT_EQ(summary.error().kind, BatchError::Kind::usage);

  bad = batch.request;
  bad.manifest = batch.inputs.string();
  bad.out_dir = batch.inputs.string();
  summary = fill_batch(bad, {});
  ASSERT_FALSE(summary.ok());
  EXPECT_EQ(summary.error().kind, BatchError::Kind::usage);

  bad = batch.request;
  bad.manifest = (batch.dir / "missing.txt").string();
  summary = fill_batch(bad, {});
  ASSERT_FALSE(summary.ok());
  EXPECT_EQ(summary.error().kind, BatchError::Kind::io);
  fs::remove_all(batch.dir);
}

TEST(Batch, OutputNames) {
  EXPECT_EQ(batch_output_path("/a/b/trial.TRC", "/out", ""), fs::path("/out/trial.TRC"));
  EXPECT_EQ(batch_output_path("/a/b/trial.trc", "/out", "c3d"), fs::path("/out/trial.c3d"));
  EXPECT_EQ(batch_output_path("trial.v2.csv", "o", ".csv"), fs::path("o/trial.v2.csv"));
}

}  // namespace
}  // namespace markerfill::app
