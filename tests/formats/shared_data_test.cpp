// Checks every reader against the statistics of /work/shared/data/MANIFEST.md, for every file
// there (C3D, TRC, CSV). Skipped when the shared data directory is absent.

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "markerfill/formats/trial_io.hpp"
#include "test_support.hpp"

namespace markerfill::formats {
namespace {

using testing::shared_available;
using testing::shared_dir;

struct ManifestEntry {
  std::ptrdiff_t frames = -1;
  std::ptrdiff_t markers = -1;
  std::optional<double> rate_hz;  // nullopt = "not stored"
  std::string units;              // "" = "-"
  std::ptrdiff_t missing = -1;
  std::optional<std::int64_t> first_frame;
  std::vector<std::string> labels;
};

std::string trim(const std::string& text) {
  const std::size_t begin = text.find_first_not_of(" \t");
  const std::size_t end = text.find_last_not_of(" \t\r");
  return begin == std::string::npos ? std::string() : text.substr(begin, end - begin + 1);
}

std::vector<std::string> split(const std::string& text, const std::string& separator) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (true) {
    const std::size_t end = text.find(separator, start);
    out.push_back(text.substr(start, end == std::string::npos ? std::string::npos : end - start));
    if (end == std::string::npos) return out;
    start = end + separator.size();
  }
}

bool is_data_file(const std::string& name) {
  for (const char* ext : {".c3d", ".trc", ".csv"}) {
    const std::string e = ext;
    if (name.size() > e.size() && name.compare(name.size() - e.size(), e.size(), e) == 0) {
      return true;
    }
  }
  return false;
}

// Table rows give frames, markers, Hz and units; the per-file sections give the missing count
// ("(residual<0: 226)", "(none)"), the first frame and the labels.
std::map<std::string, ManifestEntry> parse_manifest(const std::string& text) {
  std::map<std::string, ManifestEntry> entries;
  std::istringstream in(text);
  std::string line;
  std::string section;
  while (std::getline(in, line)) {
    if (line.rfind("| ", 0) == 0) {
      const std::vector<std::string> cells = split(line, "|");
      if (cells.size() < 8) continue;
      const std::string name = trim(cells[1]);
      if (!is_data_file(name)) continue;
      ManifestEntry& entry = entries[name];
      entry.frames = std::stol(trim(cells[3]));
      entry.markers = std::stol(trim(cells[4]));
      const std::string hz = trim(cells[5]);
      if (hz.find("not stored") == std::string::npos) entry.rate_hz = std::stod(hz);
      entry.units = trim(cells[6]) == "-" ? "" : trim(cells[6]);
    } else if (line.rfind("### ", 0) == 0) {
      section = trim(line.substr(4));
    } else if (!section.empty() && entries.count(section) != 0) {
      ManifestEntry& entry = entries[section];
      if (line.rfind("- missing samples", 0) == 0) {
        const std::size_t open = line.find('(');
        const std::size_t close = line.find(')', open);
        const std::string inside = line.substr(open + 1, close - open - 1);
        entry.missing = inside == "none" ? 0 : std::stol(inside.substr(inside.rfind(':') + 1));
      } else if (line.rfind("- format:", 0) == 0) {
        const std::size_t at = line.find("first frame ");
        if (at != std::string::npos) entry.first_frame = std::stoll(line.substr(at + 12));
      } else if (line.rfind("- labels (", 0) == 0) {
        entry.labels = split(line.substr(line.find("): ") + 3), ", ");
        for (std::string& label : entry.labels) label = trim(label);
      }
    }
  }
  return entries;
}

class SharedData : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!shared_available()) {
      GTEST_SKIP() << "shared data not present at " << shared_dir();
    }
    entries_ = parse_manifest(testing::file_text(shared_dir() / "MANIFEST.md"));
  }
  std::map<std::string, ManifestEntry> entries_;
};

TEST_F(SharedData, ManifestListsEveryDataFile) {
  std::size_t c3d_files = 0;
  for (const auto& item : std::filesystem::directory_iterator(shared_dir())) {
    const std::string name = item.path().filename().string();
    if (!is_data_file(name)) continue;
    c3d_files += item.path().extension() == ".c3d";
    EXPECT_EQ(entries_.count(name), 1U) << name << " is not described in the MANIFEST";
  }
  EXPECT_GE(c3d_files, 13U);
  EXPECT_EQ(entries_.size(), 21U);
}

TEST_F(SharedData, EveryFileMatchesItsManifestStatistics) {
  ASSERT_FALSE(entries_.empty());
  for (const auto& [name, expected] : entries_) {
    SCOPED_TRACE(name);
    Result<Trial> read = read_trial(shared_dir() / name);
    ASSERT_TRUE(read.ok()) << read.error().message;
    const Trial& trial = read.value();
    testing::expect_consistent(trial);
    EXPECT_EQ(trial.frame_count(), expected.frames);
    EXPECT_EQ(trial.marker_count(), expected.markers);
    EXPECT_EQ(trial.rate_hz, expected.rate_hz.value_or(0.0));
    EXPECT_EQ(trial.units, expected.units);
    ASSERT_GE(expected.missing, 0) << "no missing count in the MANIFEST";
    EXPECT_EQ(missing_sample_count(trial), expected.missing);
    if (expected.first_frame) {
      EXPECT_EQ(trial.first_frame, *expected.first_frame);
    }
    if (!expected.labels.empty()) {
      EXPECT_EQ(trial.labels, expected.labels);
    }
  }
}

TEST_F(SharedData, HamnerMarkerAtTheOriginIsMissingEverywhere) {
  Result<Trial> read = read_trial(shared_dir() / "opensim_hamner_subject02-running.trc");
  ASSERT_TRUE(read.ok());
  std::ptrdiff_t marker = -1;
  for (std::size_t m = 0; m < read->labels.size(); ++m) {
    if (read->labels[m] == "L.Bicep") marker = static_cast<std::ptrdiff_t>(m);
  }
  ASSERT_GE(marker, 0);
  for (std::ptrdiff_t f = 0; f < read->frame_count(); ++f) {
    ASSERT_FALSE(engine::marker_observed(read->positions, f, marker));
  }
}

TEST_F(SharedData, EveryC3dRewritesToTheSameSamples) {
  testing::TempDir dir;
  for (const auto& [name, expected] : entries_) {
    if (std::filesystem::path(name).extension() != ".c3d") continue;
    SCOPED_TRACE(name);
    Result<Trial> original = read_trial(shared_dir() / name);
    ASSERT_TRUE(original.ok());
    const std::filesystem::path copy = dir.path() / name;
    ASSERT_TRUE(write_trial(copy, original.value()).ok());
    Result<Trial> back = read_trial(copy);
    ASSERT_TRUE(back.ok()) << back.error().message;
    // Integer files are re-stored as floats: equal to float precision.
    EXPECT_TRUE(testing::matrices_match(back->positions, original->positions, 1e-7));
    EXPECT_EQ(back->labels, original->labels);
    EXPECT_EQ(back->first_frame, original->first_frame);
    EXPECT_EQ(missing_sample_count(back.value()), expected.missing);
  }
}

}  // namespace
}  // namespace markerfill::formats
