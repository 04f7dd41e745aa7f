// `markerfill fill` on C3D input keeps the file: for every bundled and shared C3D, the output
// differs from the input only in the point words of filled samples (judged by a test-only
// reader written from the C3D manual), and `fill X X` needs --in-place.

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <string>
#include <vector>

#include "c3d_manual_reader.hpp"
#include "fill_command.hpp"
#include "markerfill/formats/c3d_reader.hpp"

namespace markerfill::clients {
namespace {

namespace fs = std::filesystem;
using testing::ManualC3d;

std::vector<std::uint8_t> bytes_of(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

std::vector<fs::path> c3d_files() {
  std::vector<fs::path> out;
  for (const fs::path& dir :
       {fs::path(MARKERFILL_TEST_DATA_DIR), fs::path(MARKERFILL_SHARED_DATA_DIR)}) {
    std::error_code ec;
    for (const auto& entry : fs::directory_iterator(dir, ec)) {
      if (entry.path().extension() == ".c3d") out.push_back(entry.path());
    }
  }
  return out;
}

class TempDir {
 public:
  TempDir() {
    std::random_device device;
    path_ = fs::temp_directory_path() / ("markerfill_fill_c3d_" + std::to_string(device()));
    fs::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  [[nodiscard]] const fs::path& path() const { return path_; }

 private:
  fs::path path_;
};

// markerfill's missing rule (c3d_reader.hpp): negative 4th word, a non-finite coordinate or
// X = Y = Z = 0.
bool missing(const ManualC3d& c3d, std::size_t f, std::size_t p) {
  const double x = c3d.point_word(f, p, 0);
  const double y = c3d.point_word(f, p, 1);
  const double z = c3d.point_word(f, p, 2);
  return c3d.point_word(f, p, 3) < 0.0 || !std::isfinite(x) || !std::isfinite(y) ||
         !std::isfinite(z) || (x == 0.0 && y == 0.0 && z == 0.0);
}

// Edge gaps filled too (--edges fill), so that extrapolated samples are carried through as well.
int fill(const fs::path& input, const fs::path& output, bool in_place = false) {
  FillArgs args;
  args.input = input.string();
  args.output = output.string();
  args.quiet = true;
  args.in_place = in_place;
  args.request.edges = "fill";
  return run_fill_command(args);
}

TEST(FillC3d, EverythingButTheFilledPointWordsIsKept) {
  TempDir dir;
  const std::vector<fs::path> files = c3d_files();
  ASSERT_GE(files.size(), 10U);
  std::size_t with_analog = 0;
  std::size_t filled_total = 0;
  for (const fs::path& path : files) {
    SCOPED_TRACE(path.string());
    const fs::path out = dir.path() / path.filename();
    ASSERT_EQ(fill(path, out), 0);
    const ManualC3d before(bytes_of(path));
    const ManualC3d after(bytes_of(out));
    ASSERT_TRUE(before.ok());
    ASSERT_TRUE(after.ok());
    ASSERT_EQ(after.bytes().size(), before.bytes().size());
    ASSERT_EQ(after.frames(), before.frames());
    ASSERT_EQ(after.points(), before.points());
    EXPECT_EQ(after.parameter_section(), before.parameter_section());
    EXPECT_EQ(after.analog_block(), before.analog_block());
    EXPECT_TRUE(
        std::equal(before.bytes().begin(), before.bytes().begin() + 512, after.bytes().begin()))
        << "header block";
    with_analog += before.analog_words() > 0 ? 1 : 0;

    // Which bytes may differ: the point words of samples missing in the input.
    std::vector<bool> may_change(before.bytes().size(), false);
    std::size_t changed = 0;
    const std::size_t point_bytes = 4 * before.word_bytes();
    for (std::size_t f = 0; f < before.frames(); ++f) {
      for (std::size_t p = 0; p < before.points(); ++p) {
        const std::size_t at = before.point_offset(f, p);
        const bool same =
            std::equal(before.bytes().begin() + static_cast<std::ptrdiff_t>(at),
                       before.bytes().begin() + static_cast<std::ptrdiff_t>(at + point_bytes),
                       after.bytes().begin() + static_cast<std::ptrdiff_t>(at));
        if (same) continue;
        ++changed;
        ASSERT_TRUE(missing(before, f, p))
            << "observed sample rewritten at frame " << f << ", point " << p;
        // Filled: a valid point, 4th word exactly 0 (residual 0 = interpolated, no cameras).
        EXPECT_EQ(after.point_word(f, p, 3), 0.0) << f << "," << p;
        EXPECT_FALSE(missing(after, f, p)) << f << "," << p;
        for (std::size_t b = at; b < at + point_bytes; ++b) may_change[b] = true;
      }
    }
    for (std::size_t b = 0; b < before.bytes().size(); ++b) {
      if (!may_change[b] && before.bytes()[b] != after.bytes()[b]) {
        ADD_FAILURE() << "byte " << b << " changed outside the filled point words";
        break;
      }
    }

    // markerfill's reader agrees with the manual reader on the result, and flags the filled
    // samples (residual 0).
    formats::Result<formats::Trial> read = formats::read_c3d(out);
    ASSERT_TRUE(read.ok()) << read.error().message;
    ASSERT_EQ(static_cast<std::size_t>(read->frame_count()), after.frames());
    std::size_t filled = 0;
    for (std::size_t f = 0; f < after.frames(); ++f) {
      for (std::size_t p = 0; p < after.points(); ++p) {
        const auto fi = static_cast<std::ptrdiff_t>(f);
        const auto pi = static_cast<std::ptrdiff_t>(p);
        if (missing(after, f, p)) {
          EXPECT_TRUE(std::isnan(read->positions(fi, 3 * pi))) << f << "," << p;
          continue;
        }
        for (std::size_t k = 0; k < 3; ++k) {
          const double manual = after.point_word(f, p, k);
          EXPECT_NEAR(read->positions(fi, 3 * pi + static_cast<std::ptrdiff_t>(k)), manual,
                      1e-9 * std::max(1.0, std::abs(manual)));
        }
        if (missing(before, f, p)) {
          ++filled;
          EXPECT_EQ(read->residuals(fi, pi), 0.0);
        }
      }
    }
    EXPECT_EQ(filled, changed);
    filled_total += filled;
  }
  EXPECT_GT(filled_total, 1000U);
  EXPECT_GE(with_analog, 4U);  // c3dorg-sample01 variants at least
}

TEST(FillC3d, SameInputAndOutputNeedsInPlace) {
  TempDir dir;
  const fs::path file = dir.path() / "trial.c3d";
  fs::copy_file(fs::path(MARKERFILL_TEST_DATA_DIR) / "c3dorg-sample01_Eb015vi.c3d", file);
  const std::vector<std::uint8_t> original = bytes_of(file);
  EXPECT_EQ(fill(file, file), 2);
  EXPECT_EQ(bytes_of(file), original);
  EXPECT_EQ(fill(file, dir.path() / "." / "trial.c3d"), 2);
  EXPECT_EQ(bytes_of(file), original);

  ASSERT_EQ(fill(file, file, true), 0);
  const ManualC3d before(original);
  const ManualC3d after(bytes_of(file));
  ASSERT_TRUE(after.ok());
  EXPECT_NE(after.bytes(), original);
  EXPECT_GT(before.analog_words(), 0U);
  EXPECT_EQ(after.analog_block(), before.analog_block());
  EXPECT_EQ(after.parameter_section(), before.parameter_section());
  EXPECT_FALSE(fs::exists(file.string() + ".partial"));
}

}  // namespace
}  // namespace markerfill::clients
