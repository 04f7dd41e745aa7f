// `markerfill evaluate`: the command writes its reports and exits 0 / 1 / 2 (the evaluation
// itself is tested in tests/app/evaluation_test.cpp).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "evaluate_command.hpp"

namespace markerfill::clients {
namespace {

const std::filesystem::path tennis =
    std::filesystem::path(MARKERFILL_TEST_DATA_DIR) / "ktk_derrick_tennis-serve.c3d";

TEST(EvaluateCommand, WritesReportsAndJson) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() /
      ("markerfill_evaluate_test_" +
       std::to_string(::testing::UnitTest::GetInstance()->random_seed()));
  std::filesystem::create_directories(dir);
  EvaluateArgs args;
  args.inputs = {tennis.string()};
  args.gaps = "20";
  args.markers = "1";
  args.methods = "linear,cv-kalman";
  args.repeats = 2;
  args.out = (dir / "report.md").string();
  args.json = (dir / "results.json").string();
  args.quiet = true;
  args.no_timing = true;
  EXPECT_EQ(run_evaluate_command(args), 0);
  std::ifstream json(args.json);
  std::stringstream text;
  text << json.rdbuf();
  EXPECT_NE(text.str().find("\"cv-kalman\": {\"samples\": 40"), std::string::npos) << text.str();
  EXPECT_EQ(text.str().find("timing"), std::string::npos);
  EXPECT_TRUE(std::filesystem::exists(args.out));

  args.methods = "nope";
  EXPECT_EQ(run_evaluate_command(args), 2);
  args.methods = "linear";
  args.inputs = {(dir / "missing.c3d").string()};
  EXPECT_EQ(run_evaluate_command(args), 1);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace markerfill::clients
