#include "markerfill/engine/causal_relational.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include "markerfill/engine/rigid_transform.hpp"

namespace markerfill::engine {
namespace {

bool seen(const Vector& frame, Eigen::Index k) {
  return std::isfinite(frame(3 * k)) && std::isfinite(frame(3 * k + 1)) &&
         std::isfinite(frame(3 * k + 2));
}

constexpr int max_neighbours = 8;

}  // namespace

CausalRelational::CausalRelational(Eigen::Index marker_count, CausalRelationalOptions options)
    : marker_count_(marker_count),
      options_(options),
      distance_mean_(static_cast<std::size_t>(marker_count * marker_count), 0.0),
      distance_variance_(static_cast<std::size_t>(marker_count * marker_count), 0.0),
      distance_updates_(static_cast<std::size_t>(marker_count * marker_count), 0),
      last_seen_(static_cast<std::size_t>(marker_count)),
      last_seen_index_(static_cast<std::size_t>(marker_count), -1) {
  options_.neighbours = std::clamp(options_.neighbours, 1, max_neighbours);
  options_.stats_stride = std::max<Eigen::Index>(1, options_.stats_stride);
  options_.max_error_age = std::max<Eigen::Index>(1, options_.max_error_age);
  for (std::int64_t a = 1; a <= options_.max_error_age; a *= 2) ages_.push_back(a);
  age_error_.assign(ages_.size(), 0.0);
  age_samples_.assign(ages_.size(), 0);
  marker_error_.assign(static_cast<std::size_t>(marker_count) * ages_.size(), 0.0);
  marker_samples_.assign(static_cast<std::size_t>(marker_count) * ages_.size(), 0);
  hold_error_.assign(static_cast<std::size_t>(marker_count) * ages_.size(), 0.0);
  hold_samples_.assign(static_cast<std::size_t>(marker_count) * ages_.size(), 0);
  options_.anchor_frames = std::max(1, options_.anchor_frames);
  options_.lookahead_frames = std::max<Eigen::Index>(0, options_.lookahead_frames);
  history_.resize(
      static_cast<std::size_t>(std::max(options_.max_error_age, options_.lookahead_frames) +
                               2 * options_.anchor_frames + 1));
  anchor_.assign(static_cast<std::size_t>(marker_count), Eigen::Vector3d::Zero());
  anchor_index_.assign(static_cast<std::size_t>(marker_count), -1);
}

const CausalRelational::FramePtr& CausalRelational::frame_at(std::int64_t index) const {
  static const FramePtr none;
  const auto size = static_cast<std::int64_t>(history_.size());
  if (index < 0 || index >= frames_ || index < frames_ - size) return none;
  return history_[static_cast<std::size_t>(index % size)];
}

Eigen::Vector3d CausalRelational::anchor(Eigen::Index k, std::int64_t index, int direction) const {
  const FramePtr& ref = frame_at(index);
  const Eigen::Vector3d own = ref->segment<3>(3 * k);
  if (options_.anchor_frames <= 1) return own;
  Eigen::Vector3d sum = own;
  int count = 1;
  for (std::int64_t step = 1; count < options_.anchor_frames && step <= 2 * options_.anchor_frames;
       ++step) {
    const FramePtr& other = frame_at(index + direction * step);
    if (!other) break;
    if (!seen(*other, k)) continue;
    Eigen::Vector3d p;
    if (!transfer(k, *other, *ref, p)) continue;
    sum += p;
    ++count;
  }
  return sum / static_cast<double>(count);
}

void CausalRelational::observe(const FramePtr& frame) {
  const Vector& y = *frame;
  measure_pseudo_gap(y);
  if (frames_ % options_.stats_stride == 0) update_distance_statistics(y);
  for (Eigen::Index k = 0; k < marker_count_; ++k) {
    if (!seen(y, k)) continue;
    last_seen_[static_cast<std::size_t>(k)] = frame;
    last_seen_index_[static_cast<std::size_t>(k)] = frames_;
  }
  history_[static_cast<std::size_t>(frames_ % static_cast<std::int64_t>(history_.size()))] = frame;
  ++frames_;
  for (Eigen::Index k = 0; k < marker_count_; ++k) {
    const auto ks = static_cast<std::size_t>(k);
    const std::int64_t last = last_seen_index_[ks];
    if (last < 0 || last == frames_ - 1 || anchor_index_[ks] == last) continue;
    // The gap of marker k began with this frame.
    anchor_[ks] = frame_at(last) ? anchor(k, last, -1) : last_seen_[ks]->segment<3>(3 * k);
    anchor_index_[ks] = last;
  }
}

void CausalRelational::update_distance_statistics(const Vector& frame) {
  for (Eigen::Index i = 0; i < marker_count_; ++i) {
    if (!seen(frame, i)) continue;
    const Eigen::Vector3d pi = frame.segment<3>(3 * i);
    for (Eigen::Index j = i + 1; j < marker_count_; ++j) {
      if (!seen(frame, j)) continue;
      const double d = (frame.segment<3>(3 * j) - pi).norm();
      const std::size_t ij = pair(i, j);
      const std::uint32_t n = ++distance_updates_[ij];
      const double alpha = std::max(options_.forgetting, 1.0 / static_cast<double>(n));
      const double delta = d - distance_mean_[ij];
      distance_mean_[ij] += alpha * delta;
      distance_variance_[ij] = (1.0 - alpha) * (distance_variance_[ij] + alpha * delta * delta);
      const std::size_t ji = pair(j, i);
      distance_updates_[ji] = n;
      distance_mean_[ji] = distance_mean_[ij];
      distance_variance_[ji] = distance_variance_[ij];
    }
  }
}

bool CausalRelational::transfer(Eigen::Index k, const Vector& from, const Vector& to,
                                Eigen::Vector3d& out) const {
  return transfer_point(k, from, from.segment<3>(3 * k), to, out);
}

bool CausalRelational::transfer_point(Eigen::Index k, const Vector& from,
                                      const Eigen::Vector3d& point, const Vector& to,
                                      Eigen::Vector3d& out) const {
  // The best `neighbours` markers by score = distance variance + (1 % of the distance)²: the
  // most rigidly attached first, closer ones among equally rigid.
  std::array<Eigen::Index, max_neighbours> best{};
  std::array<double, max_neighbours> score{};
  int count = 0;
  const int wanted = options_.neighbours;
  for (Eigen::Index j = 0; j < marker_count_; ++j) {
    if (j == k || !seen(from, j) || !seen(to, j)) continue;
    const std::size_t kj = pair(k, j);
    double s = std::numeric_limits<double>::max() / 4;
    if (distance_updates_[kj] > 0) {
      const double m = distance_mean_[kj];
      s = distance_variance_[kj] + 1e-4 * m * m;
    }
    if (count == wanted && s >= score[static_cast<std::size_t>(count - 1)]) continue;
    int at = count < wanted ? count++ : count - 1;
    while (at > 0 && score[static_cast<std::size_t>(at - 1)] > s) {
      score[static_cast<std::size_t>(at)] = score[static_cast<std::size_t>(at - 1)];
      best[static_cast<std::size_t>(at)] = best[static_cast<std::size_t>(at - 1)];
      --at;
    }
    score[static_cast<std::size_t>(at)] = s;
    best[static_cast<std::size_t>(at)] = j;
  }
  if (count == 0) return false;
  Eigen::Matrix3Xd a(3, count);
  Eigen::Matrix3Xd b(3, count);
  Eigen::VectorXd w(count);
  for (int i = 0; i < count; ++i) {
    const Eigen::Index j = best[static_cast<std::size_t>(i)];
    a.col(i) = from.segment<3>(3 * j);
    b.col(i) = to.segment<3>(3 * j);
    // Weights: inverse distance variance, floored at 1 mm² (measurement noise) plus the
    // distance prior of the score.
    w(i) = 1.0 / (std::min(score[static_cast<std::size_t>(i)], 1e12) + 1.0);
  }
  const RigidTransform motion = fit_rigid(a, b, w);
  out = motion.apply(point);
  return true;
}

bool CausalRelational::predict(Eigen::Index k, const Vector& now, Eigen::Vector3d& out,
                               std::int64_t& age_frames) const {
  const FramePtr& last = last_seen_[static_cast<std::size_t>(k)];
  if (!last) return false;
  // `now` is the frame observed last.
  age_frames =
      std::max<std::int64_t>(1, frames_ - 1 - last_seen_index_[static_cast<std::size_t>(k)]);
  return transfer(k, *last, now, out);
}

void CausalRelational::measure_pseudo_gap(const Vector& frame) {
  const std::size_t bucket = next_bucket_;
  next_bucket_ = (next_bucket_ + 1) % ages_.size();
  const std::int64_t age = ages_[bucket];
  if (frames_ < age) return;
  const FramePtr& past = history_[static_cast<std::size_t>(
      (frames_ - age) % static_cast<std::int64_t>(history_.size()))];
  if (!past) return;
  for (Eigen::Index k = 0; options_.hold && k < marker_count_; ++k) {
    if (!seen(frame, k) || !seen(*past, k)) continue;
    const std::size_t at = static_cast<std::size_t>(k) * ages_.size() + bucket;
    const double e2 = (frame.segment<3>(3 * k) - past->segment<3>(3 * k)).squaredNorm() / 3.0;
    const std::uint32_t n = ++hold_samples_[at];
    hold_error_[at] += std::max(0.05, 1.0 / static_cast<double>(n)) * (e2 - hold_error_[at]);
  }
  int measured = 0;
  for (Eigen::Index tries = 0; tries < marker_count_ && measured < options_.pseudo_gaps_per_frame;
       ++tries) {
    const Eigen::Index k = next_marker_;
    next_marker_ = (next_marker_ + 1) % marker_count_;
    if (!seen(frame, k) || !seen(*past, k)) continue;
    Eigen::Vector3d predicted;
    const Eigen::Vector3d reference = anchor(k, frames_ - age, -1);
    if (!transfer_point(k, *past, reference, frame, predicted)) return;
    ++measured;
    const double e2 = (predicted - frame.segment<3>(3 * k)).squaredNorm() / 3.0;
    record_standardized(predicted - frame.segment<3>(3 * k), raw_error_variance(k, age));
    const std::uint32_t n = ++age_samples_[bucket];
    age_error_[bucket] += std::max(0.02, 1.0 / static_cast<double>(n)) * (e2 - age_error_[bucket]);
    const std::size_t at = static_cast<std::size_t>(k) * ages_.size() + bucket;
    const std::uint32_t nk = ++marker_samples_[at];
    marker_error_[at] += std::max(0.05, 1.0 / static_cast<double>(nk)) * (e2 - marker_error_[at]);
  }
}

namespace {

// Per-axis error variance at `age` from per-bucket means (buckets with samples), linear in
// log(age) between buckets; beyond the last measured age it grows with the square of the age
// (a drift at constant speed).
double interpolate(const std::vector<std::int64_t>& ages, const double* error,
                   const std::uint32_t* samples, std::int64_t age_frames, double prior) {
  const double age = static_cast<double>(std::max<std::int64_t>(1, age_frames));
  int below = -1;
  int above = -1;
  for (std::size_t b = 0; b < ages.size(); ++b) {
    if (samples[b] == 0) continue;
    if (static_cast<double>(ages[b]) <= age) below = static_cast<int>(b);
    if (static_cast<double>(ages[b]) >= age && above < 0) above = static_cast<int>(b);
  }
  constexpr double floor = 1e-2;  // mm²: rounding and measurement level
  if (below < 0 && above < 0) return prior;
  if (below < 0) return std::max(floor, error[above]);
  if (above < 0) {
    const double a = static_cast<double>(ages[static_cast<std::size_t>(below)]);
    return std::max(floor, error[below] * (age / a) * (age / a));
  }
  if (below == above) return std::max(floor, error[below]);
  const double a0 = std::log(static_cast<double>(ages[static_cast<std::size_t>(below)]));
  const double a1 = std::log(static_cast<double>(ages[static_cast<std::size_t>(above)]));
  const double f = (std::log(age) - a0) / (a1 - a0);
  return std::max(floor, (1.0 - f) * error[below] + f * error[above]);
}

}  // namespace

double CausalRelational::error_variance(std::int64_t age_frames) const {
  return interpolate(ages_, age_error_.data(), age_samples_.data(), age_frames,
                     options_.prior_error_variance);
}

void CausalRelational::record_standardized(const Eigen::Vector3d& error, double variance) {
  if (!(variance > 0.0) || !std::isfinite(variance)) return;
  constexpr std::size_t capacity = 768;
  for (int a = 0; a < 3; ++a) {
    const double z = std::abs(error(a)) / std::sqrt(variance);
    if (standardized_.size() < capacity) {
      standardized_.push_back(z);
    } else {
      standardized_[standardized_next_] = z;
      standardized_next_ = (standardized_next_ + 1) % capacity;
    }
  }
  if (++standardized_updates_ % 64 != 0 || standardized_.size() < 96) return;
  // σ' = c·σ with c the geometric mean of the scale that puts 68.3 % of |z| within 1 and the
  // one that puts 95.4 % within 2.
  std::vector<double> z = standardized_;
  const auto quantile = [&z](double q) {
    const auto at = static_cast<std::ptrdiff_t>(q * static_cast<double>(z.size() - 1));
    std::nth_element(z.begin(), z.begin() + at, z.end());
    return z[static_cast<std::size_t>(at)];
  };
  const double c1 = quantile(0.6827);
  const double c2 = quantile(0.9545) / 2.0;
  calibration_ = std::clamp(c1 * c2, 0.05, 20.0);
}

double CausalRelational::error_variance(Eigen::Index k, std::int64_t age_frames) const {
  return calibration_ * raw_error_variance(k, age_frames);
}

double CausalRelational::raw_error_variance(Eigen::Index k, std::int64_t age_frames) const {
  // Per bucket: (n_k·v_k + 3·v_pooled) / (n_k + 3).
  constexpr double prior_samples = 3.0;
  const std::size_t B = ages_.size();
  const std::size_t at = static_cast<std::size_t>(k) * B;
  std::vector<double> shrunk(B);
  std::vector<std::uint32_t> samples(B);
  for (std::size_t b = 0; b < B; ++b) {
    const double nk = static_cast<double>(marker_samples_[at + b]);
    if (age_samples_[b] == 0) {
      shrunk[b] = marker_error_[at + b];
      samples[b] = marker_samples_[at + b];
      continue;
    }
    shrunk[b] = (nk * marker_error_[at + b] + prior_samples * age_error_[b]) / (nk + prior_samples);
    samples[b] = age_samples_[b] + marker_samples_[at + b];
  }
  return interpolate(ages_, shrunk.data(), samples.data(), age_frames,
                     options_.prior_error_variance);
}

double CausalRelational::hold_error_variance(Eigen::Index k, std::int64_t age_frames) const {
  const std::size_t at = static_cast<std::size_t>(k) * ages_.size();
  return interpolate(ages_, hold_error_.data() + at, hold_samples_.data() + at, age_frames,
                     std::numeric_limits<double>::infinity());
}

bool CausalRelational::estimate(Eigen::Index k, const Vector& from, const Vector& to,
                                std::int64_t age_frames, Eigen::Vector3d& out, double& variance,
                                std::uint8_t& predictors) const {
  return estimate(k, from, from.segment<3>(3 * k), to, age_frames, out, variance, predictors);
}

bool CausalRelational::estimate(Eigen::Index k, const Vector& from,
                                const Eigen::Vector3d& reference, const Vector& to,
                                std::int64_t age_frames, Eigen::Vector3d& out, double& variance,
                                std::uint8_t& predictors) const {
  const Eigen::Vector3d& held = reference;
  const double hold_var =
      options_.hold ? hold_error_variance(k, age_frames) : std::numeric_limits<double>::infinity();
  Eigen::Vector3d moved;
  if (!transfer_point(k, from, reference, to, moved)) {
    if (!options_.hold) return false;
    out = held;
    variance = std::isfinite(hold_var) ? hold_var : options_.prior_error_variance * 100.0;
    predictors = predictor_local;
    return true;
  }
  const double moved_var = error_variance(k, age_frames);
  if (!std::isfinite(hold_var)) {
    out = moved;
    variance = moved_var;
    predictors = predictor_relational;
    return true;
  }
  // The winner alone when it is clearly better (100× smaller variance), else inverse-variance
  // weights.
  if (moved_var * 100.0 < hold_var || hold_var * 100.0 < moved_var) {
    const bool moved_wins = moved_var < hold_var;
    out = moved_wins ? moved : held;
    variance = moved_wins ? moved_var : hold_var;
    predictors = moved_wins ? predictor_relational : predictor_local;
    return true;
  }
  const double wm = 1.0 / moved_var;
  const double wh = 1.0 / hold_var;
  out = (wm * moved + wh * held) / (wm + wh);
  variance = 1.0 / (wm + wh);
  predictors = predictor_relational | predictor_local;
  return true;
}

bool CausalRelational::estimate_forward(Eigen::Index k, const Vector& now, Eigen::Vector3d& out,
                                        double& variance, std::uint8_t& predictors,
                                        std::int64_t& age_frames) const {
  const FramePtr& last = last_seen_[static_cast<std::size_t>(k)];
  if (!last) return false;
  const auto ks = static_cast<std::size_t>(k);
  age_frames = std::max<std::int64_t>(1, frames_ - 1 - last_seen_index_[ks]);
  const Eigen::Vector3d reference =
      anchor_index_[ks] == last_seen_index_[ks] ? anchor_[ks] : last->segment<3>(3 * k);
  return estimate(k, *last, reference, now, age_frames, out, variance, predictors);
}

bool CausalRelational::estimate_backward(Eigen::Index k, std::int64_t index, Eigen::Vector3d& out,
                                         double& variance, std::uint8_t& predictors,
                                         std::int64_t& age_frames) const {
  const FramePtr& now = frame_at(index);
  if (!now || last_seen_index(k) <= index) return false;
  for (std::int64_t e = index + 1; e < frames_; ++e) {
    const FramePtr& later = frame_at(e);
    if (!later || !seen(*later, k)) continue;
    age_frames = e - index;
    return estimate(k, *later, anchor(k, e, +1), *now, age_frames, out, variance, predictors);
  }
  return false;
}

std::vector<CausalRelational::FramePtr> CausalRelational::recent_frames() const {
  std::vector<FramePtr> out;
  const auto size = static_cast<std::int64_t>(history_.size());
  for (std::int64_t t = std::max<std::int64_t>(0, frames_ - size); t < frames_; ++t) {
    const FramePtr& f = history_[static_cast<std::size_t>(t % size)];
    if (f) out.push_back(f);
  }
  return out;
}

void blend_bidirectional(const Eigen::Vector3d& forward, double forward_variance,
                         std::int64_t forward_age, const Eigen::Vector3d& backward,
                         double backward_variance, std::int64_t backward_age, Eigen::Vector3d& out,
                         double& variance) {
  const double a = static_cast<double>(std::max<std::int64_t>(1, forward_age));
  const double b = static_cast<double>(std::max<std::int64_t>(1, backward_age));
  const double w = a / (a + b);
  out = (1.0 - w) * forward + w * backward;
  // The two errors are treated as uncorrelated.
  variance = (1.0 - w) * (1.0 - w) * forward_variance + w * w * backward_variance;
}

}  // namespace markerfill::engine
