#include "file_io.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "test_support.hpp"

namespace markerfill::formats::detail {
namespace {

using formats::testing::TempDir;

TEST(FileIo, WritesAndReadsBackBinaryBytes) {
  TempDir dir;
  const std::filesystem::path path = dir.path() / "bytes.bin";
  std::string bytes;
  for (int i = 0; i < 70000; ++i) {
    bytes.push_back(static_cast<char>(i * 7 % 256));
  }
  ASSERT_TRUE(write_file(path, bytes).ok());
  EXPECT_FALSE(std::filesystem::exists(dir.path() / "bytes.bin.partial"));
  Result<std::string> text = read_file_text(path);
  ASSERT_TRUE(text.ok()) << text.error().message;
  EXPECT_EQ(text.value(), bytes);
  Result<std::vector<std::uint8_t>> raw = read_file_bytes(path);
  ASSERT_TRUE(raw.ok());
  ASSERT_EQ(raw->size(), bytes.size());
  EXPECT_EQ((*raw)[1], 7);
}

TEST(FileIo, ReadsAnEmptyFile) {
  TempDir dir;
  const std::filesystem::path path = dir.path() / "empty.csv";
  ASSERT_TRUE(write_file(path, "").ok());
  Result<std::string> text = read_file_text(path);
  ASSERT_TRUE(text.ok());
  EXPECT_TRUE(text->empty());
}

TEST(FileIo, MissingFileIsAnErrorNamingIt) {
  TempDir dir;
  const std::filesystem::path path = dir.path() / "nope.c3d";
  Result<std::vector<std::uint8_t>> bytes = read_file_bytes(path);
  ASSERT_FALSE(bytes.ok());
  EXPECT_EQ(bytes.error().message.rfind(path.string() + ": cannot open", 0), 0U)
      << bytes.error().message;
}

TEST(FileIo, DirectoryIsAnError) {
  TempDir dir;
  Result<std::string> text = read_file_text(dir.path());
  ASSERT_FALSE(text.ok());
  EXPECT_NE(text.error().message.find("directory"), std::string::npos);
}

TEST(FileIo, UnwritableLocationIsAnError) {
  TempDir dir;
  const Result<void> written = write_file(dir.path() / "no_such_dir" / "out.trc", "x");
  ASSERT_FALSE(written.ok());
  EXPECT_NE(written.error().message.find("out.trc"), std::string::npos);
}

}  // namespace
}  // namespace markerfill::formats::detail
