#include "markerfill/formats/trial_io.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <random>

#include "test_support.hpp"

namespace markerfill::formats {
namespace {

using testing::bundled;

TEST(FormatFromExtension, IgnoresLetterCase) {
  EXPECT_EQ(format_from_extension("a/walk.c3d"), FileFormat::c3d);
  EXPECT_EQ(format_from_extension("WALK.C3D"), FileFormat::c3d);
  EXPECT_EQ(format_from_extension("run.Trc"), FileFormat::trc);
  EXPECT_EQ(format_from_extension("gait-raw.c3d.csv"), FileFormat::csv);
  EXPECT_FALSE(format_from_extension("notes.txt").has_value());
  EXPECT_EQ(format_from_extension("walk.TSV"), FileFormat::qtm_tsv);
  EXPECT_FALSE(format_from_extension("c3d").has_value());
  EXPECT_STREQ(to_string(FileFormat::trc), "TRC");
}

TEST(ReadTrial, DispatchesOnTheExtension) {
  Result<Trial> c3d = read_trial(bundled("c3dorg-sample01_Eb015vi.c3d"));
  ASSERT_TRUE(c3d.ok()) << c3d.error().message;
  EXPECT_EQ(c3d->source_format.rfind("C3D DEC", 0), 0U);
  Result<Trial> trc = read_trial(bundled("btk_sprint-motion.trc"));
  ASSERT_TRUE(trc.ok());
  EXPECT_EQ(trc->source_format.rfind("TRC", 0), 0U);
  ReadOptions options;
  options.fallback_units = "mm";
  Result<Trial> csv = read_trial(bundled("mogapfill_gait-raw.csv"), options);
  ASSERT_TRUE(csv.ok());
  EXPECT_EQ(csv->units, "mm");
}

TEST(ReadTrial, UnknownExtensionIsAnErrorValue) {
  testing::TempDir dir;
  const std::filesystem::path notes = dir.path() / "notes.txt";
  { std::ofstream(notes) << "1,2,3\n"; }  // no format's signature
  Result<Trial> read = read_trial(notes);
  ASSERT_FALSE(read.ok());
  EXPECT_EQ(read.error().message,
            notes.string() + ": unknown file extension '.txt' (expected .c3d, .trc, .csv or .tsv)");
  const std::filesystem::path readme = dir.path() / "README";
  { std::ofstream(readme) << "hello\n"; }
  Result<Trial> none = read_trial(readme);
  ASSERT_FALSE(none.ok());
  EXPECT_EQ(none.error().message,
            readme.string() + ": no file extension (expected .c3d, .trc, .csv or .tsv)");
}

TEST(ReadTrial, MissingFileIsAnErrorValue) {
  Result<Trial> read = read_trial("/nonexistent_dir_for_markerfill/walk.C3D");
  ASSERT_FALSE(read.ok());
  EXPECT_EQ(read.error().message.rfind("/nonexistent_dir_for_markerfill/walk.C3D: cannot open", 0),
            0U)
      << read.error().message;
}

TEST(WriteTrial, RoundTripsThroughEveryFormat) {
  testing::TempDir dir;
  std::mt19937_64 rng(2024);
  testing::RandomTrialSpec spec;
  spec.frames = 30;
  spec.markers = 4;
  Trial trial = testing::random_trial(rng, spec);
  trial.rate_hz = 100.0;
  for (const char* name : {"out.c3d", "OUT.TRC", "out.Csv"}) {
    SCOPED_TRACE(name);
    const std::filesystem::path path = dir.path() / name;
    const Result<void> written = write_trial(path, trial);
    ASSERT_TRUE(written.ok()) << written.error().message;
    ReadOptions options;
    options.fallback_units = trial.units;
    Result<Trial> back = read_trial(path, options);
    ASSERT_TRUE(back.ok()) << back.error().message;
    EXPECT_EQ(back->labels, trial.labels);
    EXPECT_EQ(back->units, trial.units);
    EXPECT_EQ(back->rate_hz, 100.0);
    EXPECT_EQ(back->first_frame, trial.first_frame);
    const double tolerance = format_from_extension(path) == FileFormat::c3d ? 1e-7 : 0.0;
    EXPECT_TRUE(testing::matrices_match(back->positions, trial.positions, tolerance));
  }
}

TEST(WriteTrial, UnknownExtensionWritesNothing) {
  testing::TempDir dir;
  const std::filesystem::path path = dir.path() / "out.json";
  const Result<void> written = write_trial(path, Trial{});
  ASSERT_FALSE(written.ok());
  EXPECT_NE(written.error().message.find("unknown file extension '.json'"), std::string::npos);
  EXPECT_FALSE(std::filesystem::exists(path));
}

}  // namespace
}  // namespace markerfill::formats
