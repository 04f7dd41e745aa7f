#pragma once

// Helpers shared by the formats tests: data locations, random trials, comparisons.

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "markerfill/formats/trial.hpp"

namespace markerfill::formats::testing {

inline std::filesystem::path bundled(const std::string& name) {
  return std::filesystem::path(MARKERFILL_TEST_DATA_DIR) / name;
}

inline std::filesystem::path shared_dir() {
  return MARKERFILL_SHARED_DATA_DIR;
}

inline bool shared_available() {
  std::error_code ec;
  return std::filesystem::exists(shared_dir() / "MANIFEST.md", ec);
}

inline std::vector<std::uint8_t> file_bytes(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

inline std::string file_text(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// A fresh directory under the system temp dir, removed at destruction.
class TempDir {
 public:
  TempDir() {
    std::random_device device;
    path_ = std::filesystem::temp_directory_path() /
            ("markerfill_formats_" + std::to_string(device()) + "_" + std::to_string(device()));
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  [[nodiscard]] const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

struct RandomTrialSpec {
  std::ptrdiff_t frames = 10;
  std::ptrdiff_t markers = 3;
  double gap_probability = 0.1;
  bool states = false;
  bool sd = false;
  bool residuals = false;
};

// Random positions of mixed magnitude (never exactly 0, so no sample looks like the C3D / TRC
// "0,0,0 = missing" code), NaN gaps, labels with the punctuation real files use.
inline Trial random_trial(std::mt19937_64& rng, const RandomTrialSpec& spec) {
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::uniform_real_distribution<double> coordinate(-2500.0, 2500.0);
  const char* const prefixes[] = {"LASI", "R.Knee", "Derrick:C7", "marker_", "pv"};
  Trial trial;
  for (std::ptrdiff_t m = 0; m < spec.markers; ++m) {
    trial.labels.push_back(std::string(prefixes[rng() % 5]) + std::to_string(m));
  }
  const double rates[] = {50.0, 100.0, 120.0, 200.0, 59.94};
  trial.rate_hz = rates[rng() % 5];
  trial.units = (rng() % 2) != 0 ? "mm" : "m";
  trial.first_frame = 1 + static_cast<std::int64_t>(rng() % 500);
  trial.positions.resize(spec.frames, 3 * spec.markers);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (std::ptrdiff_t f = 0; f < spec.frames; ++f) {
    for (std::ptrdiff_t m = 0; m < spec.markers; ++m) {
      const bool gap = unit(rng) < spec.gap_probability;
      for (int axis = 0; axis < 3; ++axis) {
        double v = coordinate(rng) * std::pow(10.0, static_cast<double>(rng() % 5) - 2.0);
        if (v == 0.0) {
          v = 1.0;
        }
        trial.positions(f, 3 * m + axis) = gap ? nan : v;
      }
    }
  }
  const auto samples = static_cast<std::size_t>(spec.frames * spec.markers);
  if (spec.states) {
    for (std::size_t i = 0; i < samples; ++i) {
      trial.states.push_back(static_cast<engine::SampleState>(rng() % 5));
    }
  }
  if (spec.sd) {
    trial.sd.resize(spec.frames, spec.markers);
    for (std::ptrdiff_t i = 0; i < trial.sd.size(); ++i) {
      trial.sd.data()[i] = unit(rng) < 0.3 ? nan : unit(rng) * 5.0;
    }
  }
  if (spec.residuals) {
    trial.residual_step = 0.05 + unit(rng);
    trial.residuals.resize(spec.frames, spec.markers);
    for (std::ptrdiff_t i = 0; i < trial.residuals.size(); ++i) {
      trial.residuals.data()[i] =
          unit(rng) < 0.2 ? nan : static_cast<double>(rng() % 256) * trial.residual_step;
    }
  }
  return trial;
}

// Same NaN pattern and, elsewhere, values within `tolerance` (relative to max(1, |a|)).
inline ::testing::AssertionResult matrices_match(const engine::FrameMatrix& a,
                                                 const engine::FrameMatrix& b,
                                                 double tolerance = 0.0) {
  if (a.rows() != b.rows() || a.cols() != b.cols()) {
    return ::testing::AssertionFailure()
           << "shape " << a.rows() << "x" << a.cols() << " vs " << b.rows() << "x" << b.cols();
  }
  for (std::ptrdiff_t r = 0; r < a.rows(); ++r) {
    for (std::ptrdiff_t c = 0; c < a.cols(); ++c) {
      const double x = a(r, c);
      const double y = b(r, c);
      if (std::isnan(x) != std::isnan(y)) {
        return ::testing::AssertionFailure()
               << "NaN mismatch at (" << r << ", " << c << "): " << x << " vs " << y;
      }
      if (!std::isnan(x) && std::abs(x - y) > tolerance * std::max(1.0, std::abs(x))) {
        return ::testing::AssertionFailure()
               << "value mismatch at (" << r << ", " << c << "): " << x << " vs " << y;
      }
    }
  }
  return ::testing::AssertionSuccess();
}

// A readable trial never has inconsistent shapes.
inline void expect_consistent(const Trial& trial) {
  {
    const Expected<void, Error> shape = check_shape(trial);
    EXPECT_TRUE(shape) << (shape ? std::string() : shape.error().message);
  }
  EXPECT_EQ(trial.positions.cols(), 3 * trial.marker_count());
}

}  // namespace markerfill::formats::testing
