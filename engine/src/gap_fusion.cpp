#include "markerfill/engine/gap_fusion.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <map>
#include <utility>

namespace markerfill::engine {

LeaveOutPlan plan_leave_out(const FrameMatrix& frames, const std::vector<Gap>& gaps,
                            const FusionOptions& options) {
  const Eigen::Index T = frames.rows();
  const Eigen::Index N = frames.cols() / 3;
  LeaveOutPlan plan;
  plan.frames = frames;
  plan.pseudo.resize(gaps.size());
  std::vector<std::uint8_t> hidden(static_cast<std::size_t>(T * N), 0);
  std::vector<std::uint8_t> touched(static_cast<std::size_t>(T), 0);  // frames with a pseudo gap
  Eigen::Index touched_count = 0;
  const Eigen::Index budget =
      static_cast<Eigen::Index>(options.max_hidden_fraction * static_cast<double>(T));
  const auto free_observed = [&](Eigen::Index u, Eigen::Index k) {
    return hidden[static_cast<std::size_t>(u * N + k)] == 0 && marker_observed(frames, u, k);
  };

  // Gaps over the same frames share their pseudo gaps (one simulation per interval).
  struct Group {
    Eigen::Index start = 0;
    Eigen::Index length = 0;
    std::vector<Eigen::Index> together;  // markers missing throughout the interval
    std::vector<std::size_t> members;    // indices into `gaps`
    Eigen::Index trial_length = 0;       // pseudo-gap length being placed
    int next_step = 0;                   // placement cursor: step·2 + side
    bool exhausted = false;
    std::vector<std::pair<Eigen::Index, Eigen::Index>> intervals;
  };
  std::vector<Group> groups;
  std::map<std::pair<Eigen::Index, Eigen::Index>, std::size_t> group_of;
  for (std::size_t g = 0; g < gaps.size(); ++g) {
    const Gap& gap = gaps[g];
    if (!gap.interior(T) || gap.length_frames <= 0) continue;
    const std::pair<Eigen::Index, Eigen::Index> key{gap.start_frame, gap.length_frames};
    auto found = group_of.find(key);
    if (found == group_of.end()) {
      Group group;
      group.start = gap.start_frame;
      group.length = gap.length_frames;
      group.trial_length = gap.length_frames;
      for (Eigen::Index k = 0; k < N; ++k) {
        bool missing = true;
        for (Eigen::Index u = gap.start_frame; u < gap.end_frame() && missing; ++u) {
          missing = !marker_observed(frames, u, k);
        }
        if (missing) group.together.push_back(k);
      }
      found = group_of.emplace(key, groups.size()).first;
      groups.push_back(std::move(group));
    }
    groups[found->second].members.push_back(g);
  }

  // Round robin: every gap gets its nearest pseudo gap before any gets a second, so that the
  // budget of hidden frames (which the copy's own model cannot learn from) is shared fairly.
  for (int round = 0; round < options.pseudo_gaps_per_gap; ++round) {
    for (Group& group : groups) {
      if (group.exhausted || static_cast<int>(group.intervals.size()) > round) continue;
      bool placed = false;
      while (!placed) {
        const Eigen::Index L = group.trial_length;
        const Eigen::Index spacing = std::max<Eigen::Index>(2, L / 4);
        while (!placed && group.next_step < 2 * options.max_placement_steps) {
          const int step = group.next_step / 2;
          const int side = group.next_step % 2;
          ++group.next_step;
          const Eigen::Index offset = step * (L + spacing);
          const Eigen::Index p = side == 0 ? group.start + group.length + spacing + offset
                                           : group.start - spacing - L - offset;
          if (p < 1 || p + L >= T) continue;
          bool ok = true;
          for (Eigen::Index k : group.together) {
            for (Eigen::Index u = p - 1; u <= p + L && ok; ++u) ok = free_observed(u, k);
            if (!ok) break;
          }
          if (!ok) continue;
          Eigen::Index extra = 0;
          for (Eigen::Index u = p; u < p + L; ++u)
            extra += touched[static_cast<std::size_t>(u)] == 0;
          if (touched_count + extra > budget) {
            group.exhausted = true;
            break;
          }
          touched_count += extra;
          for (Eigen::Index u = p; u < p + L; ++u) {
            touched[static_cast<std::size_t>(u)] = 1;
            for (Eigen::Index k : group.together) {
              hidden[static_cast<std::size_t>(u * N + k)] = 1;
              plan.frames.row(u).segment<3>(3 * k).setConstant(std::nan(""));
            }
          }
          group.intervals.emplace_back(p, L);
          placed = true;
        }
        // No room at this length for the first pseudo gap: try half the length (fuse_gap scales
        // the error up to the gap's length), down to min_pseudo_fraction of it.
        if (placed || group.exhausted || !group.intervals.empty() ||
            group.trial_length / 2 <
                std::max<Eigen::Index>(
                    2, static_cast<Eigen::Index>(std::ceil(options.min_pseudo_fraction *
                                                           static_cast<double>(group.length))))) {
          break;
        }
        group.trial_length /= 2;
        group.next_step = 0;
      }
      if (!placed) group.exhausted = true;
    }
  }
  for (const Group& group : groups) {
    for (std::size_t g : group.members) {
      for (const auto& [p, length] : group.intervals) {
        plan.pseudo[g].push_back(Gap{gaps[g].marker, p, length});
      }
    }
  }
  return plan;
}

namespace {

// Shapes a constant 1σ over the gap like a Brownian bridge pinned at the observed ends,
// sd(a) ∝ sqrt(a·(1 − a)) at a = (i + 1) / (length + 1), keeping the mean variance.
void bridge_shape(Vector& sd) {
  const Eigen::Index n = sd.size();
  const double L = static_cast<double>(n);
  double mean_shape = 0.0;
  for (Eigen::Index i = 0; i < n; ++i) {
    const double a = static_cast<double>(i + 1) / (L + 1.0);
    mean_shape += a * (1.0 - a) / L;
  }
  for (Eigen::Index i = 0; i < n; ++i) {
    const double a = static_cast<double>(i + 1) / (L + 1.0);
    sd(i) *= std::sqrt(a * (1.0 - a) / mean_shape);
  }
}

// Mean per-axis squared distance between two estimates of a gap's positions.
double mean_axis_squared_distance(const GapPositions& a, const GapPositions& b) {
  return (a - b).squaredNorm() / (3.0 * static_cast<double>(a.rows()));
}

// The predictors' per-axis error variances on the gap itself, from their disagreement there
// (`serving`: at least 3): for independent errors E|p_i − p_j|²/3 = v_i + v_j per axis, so three
// or more predictors determine every v_i (least squares over the pairs, clamped at 0: the
// "three-cornered hat" of clock comparison, Gray & Allan 1974).
Vector disagreement_variances(const std::vector<std::optional<GapPrediction>>& real,
                              const std::vector<std::size_t>& serving) {
  const std::size_t n = serving.size();
  Matrix A = Matrix::Zero(static_cast<Eigen::Index>(n * (n - 1) / 2), static_cast<Eigen::Index>(n));
  Vector d(A.rows());
  Eigen::Index row = 0;
  for (std::size_t x = 0; x < n; ++x) {
    for (std::size_t y = x + 1; y < n; ++y, ++row) {
      A(row, static_cast<Eigen::Index>(x)) = 1.0;
      A(row, static_cast<Eigen::Index>(y)) = 1.0;
      d(row) = mean_axis_squared_distance(real[serving[x]]->positions, real[serving[y]]->positions);
    }
  }
  const Vector v = (A.transpose() * A).ldlt().solve(A.transpose() * d);
  return v.cwiseMax(0.0);
}

double prior_factor(PredictorBits bit, const FusionOptions& options) {
  for (const auto& [b, f] : options.prior_error_factor) {
    if (b == bit) return f;
  }
  return 1.0;
}

PredictorBits bit_of(PriorCandidate candidate) {
  switch (candidate) {
    case PriorCandidate::exemplar:
      return predictor_exemplar;
    case PriorCandidate::relational:
      return predictor_relational;
    case PriorCandidate::spline:
      return predictor_spline;
    case PriorCandidate::subspace:
    case PriorCandidate::published:
      break;
  }
  return predictor_subspace;
}

// No leave-out evidence for the gap: the first of FusionOptions::prior_order that serves it
// (`published` is asked only when its turn comes: it runs the published fill on first use).
// Its 1σ² is prior_disagreement_factor × its mean per-axis squared distance from the nearest
// other predictor serving the gap (the predictors' own spreads under-state errors that are far
// from them, and their spreads vary less than their errors), at least its own spread; or its own
// spread × prior_sd_scale² where nothing else serves. std::nullopt when the choice is the subspace
// smoother (the filler keeps its estimate and calibrates its 1σ) or nothing in the order serves.
std::optional<FusedGap> prior_choice(const Gap& gap, const PredictorSet& predictors,
                                     const std::vector<std::optional<GapPrediction>>& real,
                                     const std::vector<std::size_t>& serving,
                                     const FusionOptions& options, const GapPredictor* published,
                                     const ProxyEvidence* proxy) {
  // Choosing by the disagreement alone was measured worse than this order (docs/).
  std::optional<GapPrediction> from_published;
  std::optional<std::size_t> chosen;  // index into `predictors` when not the published method
  for (const PriorCandidate candidate : options.prior_order) {
    if (candidate == PriorCandidate::published) {
      if (published == nullptr) continue;
      from_published = published->predict(gap);
      if (from_published) break;
      continue;
    }
    const PredictorBits bit = bit_of(candidate);
    for (std::size_t x = 0; x < serving.size() && !chosen; ++x) {
      if (predictors[serving[x]]->bit() == bit) chosen = serving[x];
    }
    if (chosen) break;
  }
  if (!chosen && !from_published) return std::nullopt;
  // The published method against the relational fill, on the gap's frames of other markers.
  if (from_published && proxy != nullptr && *proxy) {
    for (std::size_t x : serving) {
      if (predictors[x]->bit() != predictor_relational) continue;
      const std::optional<ProxyErrors> e = (*proxy)(gap);
      if (e && e->proxies > 0 && e->relational < e->published) {
        chosen = x;
        from_published.reset();
      }
      break;
    }
  }
  if (chosen && predictors[*chosen]->bit() == predictor_subspace) return std::nullopt;
  const GapPrediction& choice = chosen ? *real[*chosen] : *from_published;
  FusedGap out;
  out.positions = choice.positions;
  out.predictors = chosen ? predictors[*chosen]->bit() : published->bit();
  std::optional<double> nearest;
  for (std::size_t x : serving) {
    if (chosen && x == *chosen) continue;
    const double d = mean_axis_squared_distance(choice.positions, real[x]->positions);
    if (std::isfinite(d) && (!nearest || d < *nearest)) nearest = d;
  }
  // Never below its own spread: predictors that coincide on the gap still share its error.
  const double spread = choice.variance.mean();
  const double sd_mse = nearest ? std::max(options.prior_disagreement_factor * *nearest, spread)
                                : options.prior_sd_scale * options.prior_sd_scale * spread;
  out.sd = Vector::Constant(gap.length_frames, std::sqrt(sd_mse));
  if (options.bridge_shape) bridge_shape(out.sd);
  return out;
}

double exponent_of(PredictorBits bit, const FusionOptions& options) {
  for (const auto& [b, e] : options.sd_length_exponent) {
    if (b == bit) return e;
  }
  return 1.0;
}

}  // namespace

std::optional<FusedGap> fuse_gap(const Gap& gap, const std::vector<Gap>& pseudo,
                                 const FrameMatrix& truth, const PredictorSet& predictors,
                                 const PredictorSet& pseudo_predictors,
                                 const FusionOptions& options, const GapPredictor* published,
                                 const ProxyEvidence* proxy) {
  const std::size_t P = predictors.size();
  std::vector<std::optional<GapPrediction>> real(P);
  std::vector<std::size_t> serving;
  for (std::size_t i = 0; i < P; ++i) {
    if (predictors[i] == nullptr || i >= pseudo_predictors.size() ||
        pseudo_predictors[i] == nullptr) {
      continue;
    }
    real[i] = predictors[i]->predict(gap);
    if (real[i]) serving.push_back(i);
  }
  if (serving.empty() && published == nullptr) return std::nullopt;
  if (pseudo.empty())
    return prior_choice(gap, predictors, real, serving, options, published, proxy);
  const bool shortened = std::any_of(pseudo.begin(), pseudo.end(), [&](const Gap& q) {
    return q.length_frames < gap.length_frames;
  });

  const std::vector<std::size_t> serving_all = serving;
  // Predictions on every pseudo gap, by predictor.
  const std::size_t Q = pseudo.size();
  std::vector<std::vector<std::optional<GapPrediction>>> simulated(P);
  for (std::size_t i : serving) {
    simulated[i].resize(Q);
    for (std::size_t q = 0; q < Q; ++q) {
      simulated[i][q] = pseudo_predictors[i]->predict(pseudo[q]);
    }
  }
  const auto truth_block = [&](const Gap& q) {
    return truth.block(q.start_frame, 3 * q.marker, q.length_frames, 3);
  };
  // A pseudo gap shorter than the gap (no room for a full-length one) stands for the gap with
  // its squared error scaled by (length / its length)^γ: errors grow away from the observed
  // ends, like a Brownian bridge (γ = 1, its mean variance over the gap is proportional to the
  // length) for the smoother and the nearest-pose fill, which are pinned to the data on both
  // sides, and like a drift (γ = 2, the error grows linearly) for the relational fill and the
  // spline, which extrapolate a motion (measured: with γ = 1 for all, half-length evidence on
  // qualisys 1 s gaps picked the relational fill at 2.3× the smoother's error).
  const auto length_scale = [&](const Gap& q, std::size_t i) {
    const double ratio = std::max(
        1.0, static_cast<double>(gap.length_frames) / static_cast<double>(q.length_frames));
    const PredictorBits bit = predictors[i]->bit();
    return bit == predictor_relational || bit == predictor_spline ? ratio * ratio : ratio;
  };
  // The same scaling for the reported 1σ, by the exponents fitted on held-out trials.
  const auto sd_length_scale = [&](const Gap& q, std::size_t i) {
    const double ratio = std::max(
        1.0, static_cast<double>(gap.length_frames) / static_cast<double>(q.length_frames));
    return std::pow(ratio, exponent_of(predictors[i]->bit(), options));
  };
  // Each predictor is measured on every pseudo gap it served (few pseudo gaps fit in a short
  // trial: none is thrown away because another predictor could not serve it).
  std::vector<double> mse(P, 0.0);
  std::vector<double> sd_mse_of(P, 0.0);  // the same, scaled by sd_length_scale
  std::vector<double> measured_count(P, 0.0);
  for (std::size_t i : serving) {
    double sse = 0.0;
    double sd_sse = 0.0;
    double coordinates = 0.0;
    for (std::size_t q = 0; q < Q; ++q) {
      if (!simulated[i][q]) continue;
      const double squared = (simulated[i][q]->positions - truth_block(pseudo[q])).squaredNorm();
      sse += length_scale(pseudo[q], i) * squared;
      sd_sse += sd_length_scale(pseudo[q], i) * squared;
      coordinates += 3.0 * static_cast<double>(pseudo[q].length_frames);
      measured_count[i] += 1.0;
    }
    if (coordinates > 0.0) {
      mse[i] = sse / coordinates;
      sd_mse_of[i] = sd_sse / coordinates;
    }
  }
  std::erase_if(serving, [&](std::size_t i) { return measured_count[i] == 0.0; });
  if (serving.empty()) {
    return prior_choice(gap, predictors, real, serving_all, options, published, proxy);
  }
  // The mix is measured on the pseudo gaps every candidate served.
  std::vector<std::size_t> usable;
  for (std::size_t q = 0; q < Q; ++q) {
    bool all = true;
    for (std::size_t i : serving) all = all && simulated[i][q].has_value();
    if (all) usable.push_back(q);
  }
  double coordinates = 0.0;
  for (std::size_t q : usable) coordinates += 3.0 * static_cast<double>(pseudo[q].length_frames);

  // The disagreement estimate counts as one more pseudo gap beside the measured ones: a pseudo
  // gap can be unlike the gap (few fit in a short trial), the gap cannot.
  if (options.disagreement_evidence && serving.size() >= 3) {
    const Vector v = disagreement_variances(real, serving);
    for (std::size_t x = 0; x < serving.size(); ++x) {
      const std::size_t i = serving[x];
      mse[i] = (measured_count[i] * mse[i] + v(static_cast<Eigen::Index>(x))) /
               (measured_count[i] + 1.0);
      sd_mse_of[i] = (measured_count[i] * sd_mse_of[i] + v(static_cast<Eigen::Index>(x))) /
                     (measured_count[i] + 1.0);
    }
  }
  // The choice and the mix weights use the evidence times each predictor's prior factor (few
  // pseudo gaps are noisy evidence; the factors are what the shared trials measured).
  std::vector<double> score(P, 0.0);
  for (std::size_t i : serving) {
    score[i] = prior_factor(predictors[i]->bit(), options) * mse[i];
  }
  std::size_t best = serving.front();
  for (std::size_t i : serving) {
    if (score[i] < score[best]) best = i;
  }
  FusedGap out;
  double chosen_mse = mse[best];
  double chosen_sd_mse = sd_mse_of[best];
  out.positions = real[best]->positions;
  out.predictors = predictors[best]->bit();
  if (serving.size() > 1 && !usable.empty()) {
    // Inverse-variance mix; a predictor with (near) zero measured error takes all the weight.
    constexpr double tiny = 1e-18;
    std::vector<double> weight(P, 0.0);
    double total = 0.0;
    for (std::size_t i : serving) {
      weight[i] = 1.0 / std::max(score[i], tiny);
      total += weight[i];
    }
    for (std::size_t i : serving) weight[i] /= total;
    double sse = 0.0;
    double sd_sse = 0.0;
    for (std::size_t q : usable) {
      GapPositions mix = GapPositions::Zero(pseudo[q].length_frames, 3);
      double scale = 0.0;
      double sd_scale = 0.0;
      for (std::size_t i : serving) {
        mix += weight[i] * simulated[i][q]->positions;
        scale += weight[i] * length_scale(pseudo[q], i);
        sd_scale += weight[i] * sd_length_scale(pseudo[q], i);
      }
      const double squared = (mix - truth_block(pseudo[q])).squaredNorm();
      sse += scale * squared;
      sd_sse += sd_scale * squared;
    }
    const double mix_mse = sse / coordinates;
    if (!(chosen_mse < options.clear_win_ratio * mix_mse)) {
      chosen_mse = mix_mse;
      chosen_sd_mse = sd_sse / coordinates;
      out.positions.setZero(gap.length_frames, 3);
      out.predictors = predictor_none;
      for (std::size_t i : serving) {
        out.positions += weight[i] * real[i]->positions;
        if (weight[i] >= options.min_named_weight) {
          out.predictors = static_cast<std::uint8_t>(out.predictors | predictors[i]->bit());
        }
      }
    }
  }
  out.measured_rms = std::sqrt(chosen_mse);
  out.shortened = shortened;
  // Pseudo gaps can be unlike the gap itself; then the predictors disagree on it by more than
  // their measured errors allow. For independent errors E|c − p_i|²/3 = v_c + v_i (per axis),
  // so D_i² − v_i estimates v_c without bias, with D_i² the mean per-axis squared distance of
  // the choice c from predictor i over the gap and v_i its measured MSE: the 1σ is raised to
  // the mean of these estimates over the other predictors when that exceeds the measured one
  // (their maximum, used before, is biased upwards and over-covered those gaps).
  double sd_mse = chosen_sd_mse;
  double raise_sum = 0.0;
  double raise_count = 0.0;
  for (std::size_t i : serving) {
    if (out.predictors == predictors[i]->bit()) continue;  // the choice itself
    raise_sum += mean_axis_squared_distance(out.positions, real[i]->positions) - sd_mse_of[i];
    raise_count += 1.0;
  }
  if (raise_count > 0.0) sd_mse = std::max(sd_mse, raise_sum / raise_count);
  out.sd = Vector::Constant(gap.length_frames, options.sd_scale * std::sqrt(sd_mse));
  if (options.bridge_shape) bridge_shape(out.sd);
  return out;
}

}  // namespace markerfill::engine
