#include "markerfill/formats/result.hpp"

#include <gtest/gtest.h>

#include <memory>
#include <string>

namespace markerfill::formats {
namespace {

TEST(IoError, PrefixesTheSourceAndStaysOnOneLine) {
  const IoError error = io_error("walk.c3d", "truncated parameter section\nat byte 512");
  EXPECT_EQ(error.message, "walk.c3d: truncated parameter section at byte 512");
  EXPECT_EQ(io_error("a\r\nb", "c").message, "a  b: c");
}

TEST(Result, HoldsAValue) {
  Result<std::string> result = std::string("abc");
  ASSERT_TRUE(result.ok());
  EXPECT_TRUE(static_cast<bool>(result));
  EXPECT_EQ(result.value(), "abc");
  EXPECT_EQ(result->size(), 3U);
  EXPECT_EQ(*result, "abc");
}

TEST(Result, HoldsAnError) {
  Result<int> result = io_error("x.trc", "bad");
  ASSERT_FALSE(result.ok());
  EXPECT_FALSE(static_cast<bool>(result));
  EXPECT_EQ(result.error().message, "x.trc: bad");
}

TEST(Result, MovesMoveOnlyValuesOut) {
  Result<std::unique_ptr<int>> result = std::make_unique<int>(7);
  ASSERT_TRUE(result.ok());
  std::unique_ptr<int> owned = std::move(result).value();
  ASSERT_NE(owned, nullptr);
  EXPECT_EQ(*owned, 7);
}

TEST(ResultVoid, DefaultIsSuccessAndErrorIsKept) {
  const Result<void> success;
  EXPECT_TRUE(success.ok());
  const Result<void> failure = io_error("out.csv", "disk full");
  ASSERT_FALSE(failure.ok());
  EXPECT_EQ(failure.error().message, "out.csv: disk full");
}

}  // namespace
}  // namespace markerfill::formats
