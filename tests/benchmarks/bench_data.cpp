#include "bench_data.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <random>

#include "markerfill/formats/trial_io.hpp"

namespace markerfill::bench {

std::vector<Recording> load_complete_recordings(std::string& source) {
  // Complete recordings (no missing sample) per the data MANIFEST / tests/data/README.md.
  const std::vector<std::string> shared_files = {"hdm05_mm_01-02_03.c3d",
                                                 "btk_sprint-motion.trc",
                                                 "ezc3d_qualisys_fullbody.c3d",
                                                 "opensim_rajagopal_motion-capture-run.trc",
                                                 "ktk_derrick_tennis-serve.c3d",
                                                 "opensim_gait2392_subject01-walk1.trc",
                                                 "opensim_rajagopal_motion-capture-walk.trc"};
  const std::vector<std::string> bundled_files = {"ktk_derrick_tennis-serve.c3d",
                                                  "btk_sprint-motion.trc"};
  const std::filesystem::path shared = MARKERFILL_SHARED_DATA_DIR;
  const bool use_shared = std::filesystem::exists(shared / shared_files.front());
  const std::filesystem::path dir =
      use_shared ? shared : std::filesystem::path(MARKERFILL_TEST_DATA_DIR);
  source = std::filesystem::weakly_canonical(dir).string();
  std::vector<Recording> out;
  for (const std::string& name : use_shared ? shared_files : bundled_files) {
    formats::Result<formats::Trial> read = formats::read_trial(dir / name);
    if (!read) continue;
    const std::optional<double> mm =
        formats::millimetres_per_unit(read->units.empty() ? "mm" : read->units);
    if (!mm || !read->positions.allFinite() || read->frame_count() < 10) continue;
    out.push_back(Recording{name, read->rate_hz, read->positions * *mm});
  }
  return out;
}

engine::FrameMatrix side_by_side(const std::vector<Recording>& recordings, Eigen::Index markers,
                                 Eigen::Index frames, std::string& description) {
  engine::FrameMatrix out(frames, 3 * markers);
  description.clear();
  Eigen::Index placed = 0;
  std::size_t slot = 0;
  while (placed < markers && !recordings.empty()) {
    const Recording& r = recordings[slot % recordings.size()];
    const auto reuse = static_cast<Eigen::Index>(slot / recordings.size());
    const Eigen::Index T = r.frames_mm.rows();
    const Eigen::Index take = std::min(r.frames_mm.cols() / 3, markers - placed);
    const Eigen::Index offset = reuse * T / 3;
    for (Eigen::Index t = 0; t < frames; ++t) {
      out.block(t, 3 * placed, 1, 3 * take) = r.frames_mm.block(((t + offset) % T), 0, 1, 3 * take);
    }
    for (Eigen::Index m = placed; m < placed + take; ++m) {
      out.col(3 * m).array() += 2000.0 * static_cast<double>(slot);
    }
    description += (description.empty() ? "" : " + ") + r.name + "[" + std::to_string(take) + "]";
    if (reuse > 0) description += "@+" + std::to_string(offset) + "f";
    placed += take;
    ++slot;
  }
  return out;
}

engine::FrameMatrix looped(const Recording& recording, Eigen::Index frames) {
  const Eigen::Index T = recording.frames_mm.rows();
  const Eigen::Index loops = (frames + T - 1) / T;
  engine::FrameMatrix out(loops * T, recording.frames_mm.cols());
  for (Eigen::Index i = 0; i < loops; ++i) out.middleRows(i * T, T) = recording.frames_mm;
  return out;
}

void punch_gaps(engine::FrameMatrix& frames_mm, double fraction, unsigned seed) {
  std::mt19937 rng(seed);
  const Eigen::Index rows = frames_mm.rows();
  const Eigen::Index markers = frames_mm.cols() / 3;
  if (rows == 0 || markers == 0) return;
  std::uniform_int_distribution<Eigen::Index> marker(0, markers - 1);
  std::uniform_int_distribution<Eigen::Index> start(0, rows - 1);
  std::uniform_int_distribution<Eigen::Index> length(10, 60);
  const auto target = static_cast<double>(rows * markers) * fraction;
  double punched = 0;
  while (punched < target) {
    const Eigen::Index m = marker(rng);
    const Eigen::Index s = start(rng);
    const Eigen::Index n = std::min(length(rng), rows - s);
    frames_mm.block(s, 3 * m, n, 3).setConstant(std::numeric_limits<double>::quiet_NaN());
    punched += static_cast<double>(n);
  }
}

double median(std::vector<double> values) {
  std::sort(values.begin(), values.end());
  const std::size_t n = values.size();
  if (n == 0) return std::nan("");
  return n % 2 == 1 ? values[n / 2] : 0.5 * (values[n / 2 - 1] + values[n / 2]);
}

}  // namespace markerfill::bench
