#include "markerfill/engine/published_predictor.hpp"

namespace markerfill::engine {

PublishedPredictor::PublishedPredictor(const FrameMatrix& frames, const OutputOptions& output)
    : frames_(frames), output_(output) {}

bool PublishedPredictor::ran() const {
  return ran_.load();
}

std::optional<GapPrediction> PublishedPredictor::predict(const Gap& gap) const {
  std::call_once(once_, [&]() {
    FillOptions options = FillOptions::published();
    options.output = output_;
    result_ = fill_offline(frames_, options);
    ran_.store(true);
  });
  return prediction_from_fill(*result_, 0, gap);
}

}  // namespace markerfill::engine
