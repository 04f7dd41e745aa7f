#include "markerfill/engine/subspace_predictor.hpp"

#include <algorithm>

namespace markerfill::engine {
namespace {

FillResult smooth(const FrameMatrix& frames, std::shared_ptr<const SubspaceModel> model,
                  const Vector& model_error, const RefineOptions& refinement,
                  const OutputOptions& output, bool refine, FillReport& report) {
  if (!refine) return fill_with_model(frames, std::move(model), output, &report);
  FrameMatrix estimate;
  FillResult result = fill_with_model(frames, std::move(model), output, &report, &estimate);
  refine_gaps(frames, estimate, model_error, result.states, refinement, result.positions,
              &result.sd);
  return result;
}

}  // namespace

std::vector<std::pair<Eigen::Index, Eigen::Index>> smoothing_windows(const FrameMatrix& frames,
                                                                     const SubspaceModel& model,
                                                                     const std::vector<Gap>& wanted,
                                                                     Eigen::Index margin_frames) {
  const Eigen::Index T = frames.rows();
  const Eigen::Index N = frames.cols() / 3;
  std::vector<std::uint8_t> complete(static_cast<std::size_t>(T), 1);
  for (Eigen::Index t = 0; t < T; ++t) {
    for (Eigen::Index k = 0; k < N; ++k) {
      if (model.active_markers[static_cast<std::size_t>(k)] != 0 &&
          !marker_observed(frames, t, k)) {
        complete[static_cast<std::size_t>(t)] = 0;
        break;
      }
    }
  }
  std::vector<std::pair<Eigen::Index, Eigen::Index>> windows;
  for (const Gap& gap : wanted) {
    if (gap.length_frames <= 0 || model.active_markers[static_cast<std::size_t>(gap.marker)] == 0)
      continue;
    Eigen::Index lo = std::max<Eigen::Index>(0, gap.start_frame);
    for (Eigen::Index seen = 0; lo > 0 && seen < margin_frames;)
      seen += complete[static_cast<std::size_t>(--lo)];
    Eigen::Index hi = std::min(T, gap.end_frame());
    for (Eigen::Index seen = 0; hi < T && seen < margin_frames; ++hi)
      seen += complete[static_cast<std::size_t>(hi)];
    windows.emplace_back(lo, hi);
  }
  std::sort(windows.begin(), windows.end());
  std::vector<std::pair<Eigen::Index, Eigen::Index>> merged;
  for (const auto& w : windows) {
    if (!merged.empty() && w.first <= merged.back().second) {
      merged.back().second = std::max(merged.back().second, w.second);
    } else {
      merged.push_back(w);
    }
  }
  return merged;
}

SubspacePredictor::SubspacePredictor(const FrameMatrix& frames,
                                     std::shared_ptr<const SubspaceModel> model,
                                     const Vector& model_error, const RefineOptions& refinement,
                                     const OutputOptions& output, bool refine, bool windowed,
                                     const std::vector<Gap>& wanted, Eigen::Index margin_frames,
                                     const TaskRunner& runner)
    : frame_count_(frames.rows()) {
  if (!windowed || !output.keep_observed) {
    windows_.push_back(Window{
        0, smooth(frames, std::move(model), model_error, refinement, output, refine, report_)});
    return;
  }
  const std::vector<std::pair<Eigen::Index, Eigen::Index>> windows =
      smoothing_windows(frames, *model, wanted.empty() ? find_gaps(frames) : wanted, margin_frames);
  report_ = FillReport{};
  report_.model = model;
  windows_.resize(windows.size());
  std::vector<FillReport> reports(windows.size());
  // Longest first, so that no long window starts when the other windows are done.
  std::vector<std::size_t> order(windows.size());
  for (std::size_t w = 0; w < order.size(); ++w) order[w] = w;
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return windows[a].second - windows[a].first > windows[b].second - windows[b].first;
  });
  run_indexed(runner, windows.size(), [&](std::size_t i) {
    const std::size_t w = order[i];
    const auto [first, last] = windows[w];
    const FrameMatrix part = frames.middleRows(first, last - first);
    windows_[w] =
        Window{first, smooth(part, model, model_error, refinement, output, refine, reports[w])};
  });
  for (std::size_t w = 0; w < windows.size(); ++w) {
    report_.coasted_frames += reports[w].coasted_frames;
    report_.steady_state_steps += reports[w].steady_state_steps;
    for (SampleState s : windows_[w].result.states) {
      report_.filled_samples += s == SampleState::filled || s == SampleState::coasted;
    }
  }
  // Outside the windows only markers the model does not know can be missing.
  for (Eigen::Index t = 0, w = 0; t < frames.rows(); ++t) {
    while (w < static_cast<Eigen::Index>(windows.size()) &&
           windows[static_cast<std::size_t>(w)].second <= t)
      ++w;
    const bool inside = w < static_cast<Eigen::Index>(windows.size()) &&
                        windows[static_cast<std::size_t>(w)].first <= t;
    for (Eigen::Index k = 0; k < frames.cols() / 3; ++k) {
      if (inside) {
        const Window& win = windows_[static_cast<std::size_t>(w)];
        report_.unfillable_samples +=
            win.result.states[static_cast<std::size_t>((t - win.first_frame) * (frames.cols() / 3) +
                                                       k)] == SampleState::unfillable;
      } else {
        report_.unfillable_samples += !marker_observed(frames, t, k);
      }
    }
  }
}

FillResult SubspacePredictor::result(const FrameMatrix& frames) const {
  if (windows_.size() == 1 && windows_.front().first_frame == 0 &&
      windows_.front().result.frame_count() == frames.rows()) {
    return windows_.front().result;
  }
  const Eigen::Index N = frames.cols() / 3;
  FillResult out = pass_through(frames);
  for (const Window& w : windows_) {
    const Eigen::Index rows = w.result.frame_count();
    out.positions.middleRows(w.first_frame, rows) = w.result.positions;
    out.sd.middleRows(w.first_frame, rows) = w.result.sd;
    std::copy(w.result.states.begin(), w.result.states.end(),
              out.states.begin() + static_cast<std::ptrdiff_t>(w.first_frame * N));
  }
  return out;
}

std::optional<GapPrediction> SubspacePredictor::predict(const Gap& gap) const {
  if (gap.length_frames <= 0 || gap.start_frame < 0 || gap.end_frame() > frame_count_) {
    return std::nullopt;
  }
  // The window holding the gap (windows never cut a gap of a modelled marker).
  auto it = std::upper_bound(windows_.begin(), windows_.end(), gap.start_frame,
                             [](Eigen::Index t, const Window& w) { return t < w.first_frame; });
  if (it == windows_.begin()) return std::nullopt;
  const Window& w = *std::prev(it);
  return prediction_from_fill(w.result, w.first_frame, gap);
}

}  // namespace markerfill::engine
