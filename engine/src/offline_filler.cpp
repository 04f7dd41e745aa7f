#include "markerfill/engine/offline_filler.hpp"

#include <algorithm>
#include <cmath>

#include "markerfill/engine/kalman_filter.hpp"
#include "markerfill/engine/published_predictor.hpp"
#include "markerfill/engine/relational_predictor.hpp"
#include "markerfill/engine/rts_smoother.hpp"
#include "markerfill/engine/spline_predictor.hpp"
#include "markerfill/engine/subspace_predictor.hpp"

namespace markerfill::engine {

FillResult pass_through(const FrameMatrix& frames) {
  const Eigen::Index T = frames.rows();
  const Eigen::Index N = frames.cols() / 3;
  FillResult result;
  result.positions = frames;
  result.states.assign(static_cast<std::size_t>(T * N), SampleState::observed);
  result.sd = FrameMatrix::Constant(T, N, std::nan(""));
  for (Eigen::Index t = 0; t < T; ++t) {
    for (Eigen::Index k = 0; k < N; ++k) {
      if (!marker_observed(frames, t, k)) {
        result.positions.row(t).segment(3 * k, 3).setConstant(std::nan(""));
        result.states[static_cast<std::size_t>(t * N + k)] = SampleState::unfillable;
      }
    }
  }
  return result;
}

FillOptions FillOptions::published() {
  FillOptions o;
  o.model.training = TrainingFrames::complete_only;
  o.model.process_noise = ProcessNoise::diff_std;
  o.model.tol = 0.0025;
  o.model.sigma_r = 1e-3;
  o.refine = false;
  o.tolerance_candidates.clear();
  o.method = FillMethod::subspace;
  return o;
}

FillOptions FillOptions::subspace() {
  FillOptions o;
  o.method = FillMethod::subspace;
  return o;
}

namespace {

// Marks every filled / coasted sample as coming from the subspace smoother.
void mark_subspace(FillResult& result) {
  result.predictors.assign(result.states.size(), predictor_none);
  for (std::size_t i = 0; i < result.states.size(); ++i) {
    const SampleState s = result.states[i];
    if (s == SampleState::filled || s == SampleState::coasted)
      result.predictors[i] = predictor_subspace;
  }
}

// Predictor set in fusion order: subspace, relational, spline, exemplar (null where the method
// leaves it out; the subspace is always built on the trial itself, it is the fallback).
// The smoother runs only near `wanted` (every gap when empty; see SubspacePredictor).
PredictorSet make_predictors(const FrameMatrix& frames,
                             const std::shared_ptr<const SubspaceModel>& model,
                             const Vector& model_error, const FillOptions& options,
                             bool with_subspace, const std::vector<Gap>& wanted) {
  PredictorSet set;
  RefineOptions refinement = options.refinement;
  refinement.spline_blend = false;  // the spline is a predictor of its own
  if (with_subspace) {
    set.push_back(std::make_unique<SubspacePredictor>(
        frames, model, model_error, refinement, options.output, options.refine, true, wanted,
        options.fusion.smoothing_margin_frames, options.run_tasks));
  } else {
    set.push_back(nullptr);
  }
  const bool fused = options.method == FillMethod::fused;
  const auto fuses = [&](PredictorBits bit) {
    return fused && (options.fused_predictors & bit) != 0;
  };
  if (fuses(predictor_relational) || options.method == FillMethod::relational) {
    set.push_back(std::make_unique<RelationalPredictor>(frames, options.relational));
  } else {
    set.push_back(nullptr);
  }
  if (fuses(predictor_spline)) {
    set.push_back(
        std::make_unique<SplinePredictor>(frames, options.refinement.max_spline_gap_frames));
  } else {
    set.push_back(nullptr);
  }
  if (fuses(predictor_exemplar) || options.method == FillMethod::exemplar) {
    set.push_back(std::make_unique<ExemplarPredictor>(frames, options.exemplar));
  } else {
    set.push_back(nullptr);
  }
  return set;
}

// Interior gaps and their leave-out plan (computed beside the tolerance selection).
struct FusionInputs {
  std::vector<Gap> gaps;
  LeaveOutPlan plan;
  // The leave-out copy's own model, fitted at the trial's widest rank; truncated to the trial
  // model's rank before use. The trial's model has learned the pseudo-gap frames (they are
  // complete there), which made its leave-out error optimistic (1σ coverage 12–40 %).
  std::optional<SubspaceModel> pseudo_model;
};

FusionInputs prepare_fusion(const FrameMatrix& frames, const SubspaceModel& widest,
                            const FillOptions& options) {
  FusionInputs in;
  const Eigen::Index T = frames.rows();
  for (const Gap& g : find_gaps(frames)) {
    if (g.interior(T)) in.gaps.push_back(g);
  }
  in.plan = plan_leave_out(frames, in.gaps, options.fusion);
  if (options.method == FillMethod::fused) {
    ModelOptions fixed = options.model;
    fixed.rank = widest.rank();
    in.pseudo_model = fit_subspace(in.plan.frames, fixed);
  }
  return in;
}

// ProxyEvidence for `gap`: its frames hidden on up to FusionOptions::proxy_markers other markers
// observed through them and on both sides (evenly spread over the eligible markers), one at a
// time; the published method and the relational fill are each measured on that copy.
std::optional<ProxyErrors> proxy_errors(const FrameMatrix& frames, const Gap& gap,
                                        const FillOptions& options) {
  const Eigen::Index N = frames.cols() / 3;
  if (!gap.interior(frames.rows())) return std::nullopt;
  std::vector<Eigen::Index> eligible;
  for (Eigen::Index k = 0; k < N; ++k) {
    bool seen = k != gap.marker;
    for (Eigen::Index u = gap.start_frame - 1; u <= gap.end_frame() && seen; ++u) {
      seen = marker_observed(frames, u, k);
    }
    if (seen) eligible.push_back(k);
  }
  const std::size_t wanted =
      std::min(eligible.size(), static_cast<std::size_t>(options.fusion.proxy_markers));
  if (wanted == 0) return std::nullopt;
  ProxyErrors out;
  FillOptions published_options = FillOptions::published();
  published_options.output = options.output;
  for (std::size_t p = 0; p < wanted; ++p) {
    const Eigen::Index k = eligible[p * eligible.size() / wanted];
    FrameMatrix copy = frames;
    copy.block(gap.start_frame, 3 * k, gap.length_frames, 3).setConstant(std::nan(""));
    const Gap q{k, gap.start_frame, gap.length_frames};
    const FillResult published = fill_offline(copy, published_options);
    const std::optional<GapPrediction> relational =
        RelationalPredictor(copy, options.relational).predict(q);
    bool served = relational.has_value();
    for (Eigen::Index u = q.start_frame; u < q.end_frame() && served; ++u) {
      const SampleState s = published.states[static_cast<std::size_t>(u * N + k)];
      served = s == SampleState::filled || s == SampleState::coasted;
    }
    if (!served) continue;
    const GapPositions truth = frames.block(q.start_frame, 3 * k, q.length_frames, 3);
    out.published +=
        (published.positions.block(q.start_frame, 3 * k, q.length_frames, 3) - truth).squaredNorm();
    out.relational += (relational->positions - truth).squaredNorm();
    ++out.proxies;
  }
  if (out.proxies == 0) return std::nullopt;
  return out;
}

FillResult fill_fused(const FrameMatrix& frames, const std::shared_ptr<const SubspaceModel>& model,
                      const Vector& model_error, const FusionInputs& in, const FillOptions& options,
                      FillReport* report) {
  const Eigen::Index N = frames.cols() / 3;
  const std::vector<Gap>& gaps = in.gaps;
  const LeaveOutPlan& plan = in.plan;
  const bool pseudo_subspace = options.method == FillMethod::fused;
  PredictorSet pseudo_set;
  PredictorSet set;
  // One set after the other, each smoothing its windows in parallel (run_indexed): building the
  // two sets at once (four threads on two cores) was slower on the speed trial of
  // docs/accuracy-fusion.md (126 against 114 ms).
  set = make_predictors(frames, model, model_error, options, true, {});
  {
    std::shared_ptr<const SubspaceModel> pseudo_model = model;
    if (pseudo_subspace && in.pseudo_model) {
      pseudo_model =
          std::make_shared<const SubspaceModel>(truncate_rank(*in.pseudo_model, model->rank()));
    }
    std::vector<Gap> pseudo_gaps;
    for (const std::vector<Gap>& p : plan.pseudo)
      pseudo_gaps.insert(pseudo_gaps.end(), p.begin(), p.end());
    pseudo_set = make_predictors(plan.frames, pseudo_model, model_error, options, pseudo_subspace,
                                 pseudo_gaps);
  }
  const auto& subspace = static_cast<const SubspacePredictor&>(*set.front());
  FillResult result = subspace.result(frames);
  mark_subspace(result);
  FillReport local = subspace.report();
  // Relational or exemplar only: the subspace is the fallback, not a candidate.
  if (!pseudo_subspace) set.front().reset();
  std::vector<double> sd_ratios;  // measured error / the subspace's own 1σ, per fused gap
  std::vector<std::uint8_t> measured(gaps.size(), 0);
  // Gaps are fused independently (the predictors are const); the results are applied in order.
  std::vector<std::optional<FusedGap>> fused_gaps(gaps.size());
  // The published method is a candidate of gaps without leave-out evidence (fused only); it runs
  // on the first such gap it is asked about, so trials without one do not pay for it.
  std::optional<PublishedPredictor> published;
  if (pseudo_subspace) published.emplace(frames, options.output);
  const GapPredictor* published_ptr = published ? &*published : nullptr;
  const ProxyEvidence proxy = [&](const Gap& gap) { return proxy_errors(frames, gap, options); };
  run_indexed(options.run_tasks, gaps.size(), [&](std::size_t g) {
    fused_gaps[g] = fuse_gap(gaps[g], plan.pseudo[g], frames, set, pseudo_set, options.fusion,
                             published_ptr, options.fusion.proxy_markers > 0 ? &proxy : nullptr);
  });
  for (std::size_t g = 0; g < gaps.size(); ++g) {
    const Gap& gap = gaps[g];
    const std::optional<FusedGap>& fused = fused_gaps[g];
    if (!fused) continue;
    ++local.fused_gaps;
    measured[g] = 1;
    double own = 0.0;
    for (Eigen::Index i = 0; i < gap.length_frames; ++i) {
      const double v = result.sd(gap.start_frame + i, gap.marker);
      own += std::isfinite(v) ? v * v : 0.0;
    }
    own = std::sqrt(own / static_cast<double>(gap.length_frames));
    if (own > 0.0 && fused->measured_rms > 0.0) sd_ratios.push_back(fused->measured_rms / own);
    for (Eigen::Index i = 0; i < gap.length_frames; ++i) {
      const Eigen::Index u = gap.start_frame + i;
      const std::size_t at = static_cast<std::size_t>(u * N + gap.marker);
      result.positions.row(u).segment<3>(3 * gap.marker) = fused->positions.row(i);
      // The fused 1σ replaces the smoother's own also where the evidence is shortened pseudo
      // gaps: flooring it at the smoother's 1σ over-covered those gaps (the choice is rarely it).
      result.sd(u, gap.marker) = fused->sd(i);
      result.predictors[at] = fused->predictors;
      if (result.states[at] != SampleState::filled && result.states[at] != SampleState::coasted) {
        result.states[at] = SampleState::filled;
      }
    }
  }
  if (options.fusion.calibrate_unmeasured && !sd_ratios.empty()) {
    std::nth_element(sd_ratios.begin(),
                     sd_ratios.begin() + static_cast<std::ptrdiff_t>(sd_ratios.size() / 2),
                     sd_ratios.end());
    // Only ever widened: the smoother's 1σ already holds half its held-out error.
    const double ratio = std::max(1.0, options.fusion.sd_scale * sd_ratios[sd_ratios.size() / 2]);
    // Every filled sample outside the measured gaps (edge gaps and unmeasured interior ones).
    std::vector<std::uint8_t> in_measured(result.states.size(), 0);
    for (std::size_t g = 0; g < gaps.size(); ++g) {
      if (measured[g] == 0) continue;
      for (Eigen::Index i = 0; i < gaps[g].length_frames; ++i) {
        in_measured[static_cast<std::size_t>((gaps[g].start_frame + i) * N + gaps[g].marker)] = 1;
      }
    }
    for (std::size_t at = 0; at < result.states.size(); ++at) {
      const SampleState st = result.states[at];
      if (in_measured[at] == 0 && (st == SampleState::filled || st == SampleState::coasted)) {
        const Eigen::Index t = static_cast<Eigen::Index>(at) / N;
        const Eigen::Index k = static_cast<Eigen::Index>(at) % N;
        result.sd(t, k) *= ratio;
      }
    }
  }
  local.filled_samples = 0;
  local.unfillable_samples = 0;
  for (SampleState s : result.states) {
    local.filled_samples += s == SampleState::filled || s == SampleState::coasted;
    local.unfillable_samples += s == SampleState::unfillable;
  }
  if (report != nullptr) *report = std::move(local);
  return result;
}

}  // namespace

FillResult fill_with_model(const FrameMatrix& frames, std::shared_ptr<const SubspaceModel> model,
                           const OutputOptions& options, FillReport* report,
                           FrameMatrix* model_estimate) {
  const Eigen::Index T = frames.rows();
  const Eigen::Index N = frames.cols() / 3;
  SubspaceKalmanFilter filter(model);
  std::vector<FilterStep> steps;
  steps.reserve(static_cast<std::size_t>(T));
  std::vector<std::vector<std::uint8_t>> masks(static_cast<std::size_t>(T));
  std::vector<std::vector<std::uint8_t>> needs(static_cast<std::size_t>(T));
  std::vector<Matrix> directions(static_cast<std::size_t>(T));
  for (Eigen::Index t = 0; t < T; ++t) {
    const std::size_t ts = static_cast<std::size_t>(t);
    const Vector y = frames.row(t).transpose();
    masks[ts] = observation_mask(*model, y);
    steps.push_back(filter.step(y, masks[ts]));
    needs[ts] = markers_to_estimate(*model, masks[ts], options);
    bool any = false;
    for (std::uint8_t n : needs[ts]) any = any || n != 0;
    if (any) directions[ts] = estimate_directions(*model, needs[ts]);
  }
  const SmoothedTrial smoothed = rts_smooth(steps, directions);
  if (model_estimate != nullptr) {
    model_estimate->resize(T, 3 * N);
    for (Eigen::Index t = 0; t < T; ++t) {
      model_estimate->row(t) =
          (model->mean + model->basis * smoothed.x[static_cast<std::size_t>(t)]).transpose();
    }
  }

  FillResult result;
  result.positions.resize(T, 3 * N);
  result.states.resize(static_cast<std::size_t>(T * N));
  result.sd.resize(T, N);
  FillReport local;
  for (Eigen::Index t = 0; t < T; ++t) {
    const std::size_t ts = static_cast<std::size_t>(t);
    const Vector& variance = smoothed.variance[ts];
    Vector positions(3 * N);
    Vector sd(N);
    write_estimate(*model, frames.row(t).transpose(), masks[ts], needs[ts], smoothed.x[ts],
                   variance, steps[ts].coasted, options, positions,
                   &result.states[ts * static_cast<std::size_t>(N)], sd);
    result.positions.row(t) = positions.transpose();
    result.sd.row(t) = sd.transpose();
    local.coasted_frames += steps[ts].coasted;
  }
  for (SampleState s : result.states) {
    local.filled_samples += s == SampleState::filled || s == SampleState::coasted;
    local.unfillable_samples += s == SampleState::unfillable;
  }
  local.model = std::move(model);
  local.steady_state_steps = filter.steady_state_steps();
  if (report != nullptr) *report = std::move(local);
  return result;
}

FillResult fill_offline(const FrameMatrix& frames, const FillOptions& options, FillReport* report) {
  ModelOptions model_options = options.model;
  // Validation blocks of ~1/20 of the trial (at least 10 frames) keep train and test apart in time.
  const Eigen::Index block = std::max<Eigen::Index>(10, frames.rows() / 20);
  const bool select = !options.tolerance_candidates.empty() && !model_options.rank;
  const bool fused = options.refine && options.method != FillMethod::subspace;
  // With a selection, the trial's model is fitted once at the smallest candidate tolerance
  // (beside the selection) and truncated to the chosen one (truncate_rank).
  ModelOptions widest_options = model_options;
  if (select) {
    widest_options.tol =
        std::min(model_options.tol, *std::min_element(options.tolerance_candidates.begin(),
                                                      options.tolerance_candidates.end()));
  }
  Vector selected_error;
  std::optional<SubspaceModel> widest;
  std::optional<FusionInputs> fusion;
  run_tasks(options.run_tasks, {
                                   [&]() {
                                     if (select) {
                                       model_options.tol = select_tolerance(
                                           frames, model_options, options.tolerance_candidates,
                                           block, &selected_error);
                                     }
                                   },
                                   [&]() {
                                     widest = fit_subspace(frames, widest_options);
                                     if (widest && fused)
                                       fusion = prepare_fusion(frames, *widest, options);
                                   },
                               });
  std::optional<SubspaceModel> model;
  if (widest) {
    model = select
                ? truncate_rank(*widest, rank_for_options(widest->singular_values, model_options))
                : std::move(*widest);
  }
  if (!model) {
    FillResult result = pass_through(frames);
    if (report != nullptr) {
      *report = FillReport{};
      for (SampleState s : result.states)
        report->unfillable_samples += s == SampleState::unfillable;
    }
    return result;
  }
  std::shared_ptr<const SubspaceModel> shared =
      std::make_shared<const SubspaceModel>(std::move(*model));
  if (!options.refine) {
    FillResult result = fill_with_model(frames, shared, options.output, report);
    mark_subspace(result);
    if (report != nullptr) report->tolerance = model_options.tol;
    return result;
  }
  const Vector model_error = selected_error.size() == frames.cols() / 3
                                 ? selected_error
                                 : held_out_marker_error(frames, model_options, block);
  if (fused) {
    FillResult result = fill_fused(frames, shared, model_error, *fusion, options, report);
    if (report != nullptr) report->tolerance = model_options.tol;
    return result;
  }
  FrameMatrix estimate;
  FillResult result = fill_with_model(frames, shared, options.output, report, &estimate);
  refine_gaps(frames, estimate, model_error, result.states, options.refinement, result.positions,
              &result.sd);
  mark_subspace(result);
  if (report != nullptr) report->tolerance = model_options.tol;
  return result;
}

}  // namespace markerfill::engine
