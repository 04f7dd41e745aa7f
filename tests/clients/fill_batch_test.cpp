// `markerfill fill --batch`: exit codes over real files (the batch itself is tested in
// tests/app/batch_test.cpp).
#include <gtest/gtest.h>
#include <stdlib.h>

#include <filesystem>
#include <fstream>

#include "fill_command.hpp"

namespace markerfill::clients {
namespace {

namespace fs = std::filesystem;

const fs::path data_dir(MARKERFILL_TEST_DATA_DIR);

fs::path scratch() {
  const fs::path dir = fs::temp_directory_path() /
                       ("markerfill_fill_batch_test_" +
                        std::to_string(::testing::UnitTest::GetInstance()->random_seed()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

TEST(FillBatchCommand, ExitCodes) {
  const fs::path dir = scratch();
  fs::create_directories(dir / "in");
  fs::copy_file(data_dir / "codamotion_ADemo1_integer.c3d", dir / "in" / "a.c3d");
  fs::copy_file(data_dir / "mogapfill_gait-raw.csv", dir / "in" / "b.csv");
  std::ofstream(dir / "in" / "broken.trc") << "not a TRC file\n";

  FillArgs args;
  args.batch = (dir / "in").string();
  args.out_dir = (dir / "out").string();
  args.out_ext = "c3d";
  args.rate_hz = 100.0;
  args.jobs = 2;
  args.quiet = true;
  EXPECT_EQ(run_fill_command(args), 1);  // broken.trc failed, the others are written
  EXPECT_TRUE(fs::exists(dir / "out" / "a.c3d"));
  EXPECT_TRUE(fs::exists(dir / "out" / "b.c3d"));
  EXPECT_TRUE(fs::exists(dir / "out" / "markerfill-batch.json"));

  fs::remove(dir / "in" / "broken.trc");
  EXPECT_EQ(run_fill_command(args), 0);  // ok or skipped

  FillArgs bad = args;
  bad.shard = "2/2";
  EXPECT_EQ(run_fill_command(bad), 2);
  bad = args;
  bad.input = (dir / "in" / "a.c3d").string();
  EXPECT_EQ(run_fill_command(bad), 2);
  bad = args;
  bad.request.method = "nope";
  EXPECT_EQ(run_fill_command(bad), 2);
  bad = args;
  bad.batch = (dir / "missing.txt").string();
  EXPECT_EQ(run_fill_command(bad), 1);

  // No --shard: the Kubernetes index needs its count.
  ASSERT_EQ(setenv("JOB_COMPLETION_INDEX", "1", 1), 0);
  EXPECT_EQ(run_fill_command(args), 2);
  ASSERT_EQ(setenv("MARKERFILL_SHARD_COUNT", "2", 1), 0);
  EXPECT_EQ(run_fill_command(args), 0);
  EXPECT_TRUE(fs::exists(dir / "out" / "markerfill-batch.shard-1-of-2.json"));
  unsetenv("JOB_COMPLETION_INDEX");
  unsetenv("MARKERFILL_SHARD_COUNT");

  FillArgs single;
  single.quiet = true;
  single.input = (dir / "in" / "a.c3d").string();
  EXPECT_EQ(run_fill_command(single), 2);  // no OUTPUT
  fs::remove_all(dir);
}

}  // namespace
}  // namespace markerfill::clients
