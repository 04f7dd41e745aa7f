#pragma once

#include <functional>
#include <optional>
#include <utility>
#include <vector>

#include "markerfill/engine/gap_predictor.hpp"

namespace markerfill::engine {

// A candidate of the fill of a gap without leave-out evidence (FusionOptions::prior_order): one
// of the fused predictors, or the published method.
enum class PriorCandidate : std::uint8_t { exemplar, published, relational, subspace, spline };

struct FusionOptions {
  // Leave-out simulations per gap: stretches of the same length, nearest first, alternating
  // after / before the gap, spaced max(2, length / 4) frames apart.
  int pseudo_gaps_per_gap = 4;
  int max_placement_steps = 12;  // placements tried on each side
  // With no room for a pseudo gap of the gap's length, pseudo gaps of half the length (then a
  // quarter, ...) down to this fraction of it are tried; their error is scaled to the length
  // by each predictor's growth law, see fuse_gap.
  double min_pseudo_fraction = 0.25;
  // At most this fraction of the frames holds a pseudo gap: the copy's subspace model learns
  // from the frames left complete, so hiding more would make it (and its measured error) worse
  // than the trial's own model. Placed round robin, nearest first, across the gaps.
  double max_hidden_fraction = 0.3;
  // Multiplies the measured error (raised where the predictors disagree on the gap, see
  // fuse_gap) to give the reported 1σ; calibrated on held-out trials, not the shared test set
  // (docs/accuracy-fusion.md, "Coverage of the reported sd").
  double sd_scale = 0.9;
  // For the reported 1σ only (the choice keeps the growth laws of fuse_gap): a shortened pseudo
  // gap's squared error is scaled to the gap's length by (length / its length)^exponent, the
  // exponent fitted per predictor on the held-out trials (median over gaps, every gap measured on
  // half- and quarter-length pseudo gaps against its own error). Predictors not listed: 1.
  std::vector<std::pair<PredictorBits, double>> sd_length_exponent{{predictor_subspace, 0.9},
                                                                   {predictor_relational, 0.1},
                                                                   {predictor_spline, 2.0},
                                                                   {predictor_exemplar, 0.3}};
  // Gaps with no leave-out evidence (trial edges, no room for a pseudo gap) keep the subspace
  // estimate; their 1σ is multiplied by the trial's median ratio of measured error to the
  // subspace 1σ over the gaps that were measured (when there is one).
  bool calibrate_unmeasured = true;
  // Shape the 1σ over the gap like a Brownian bridge pinned at the observed ends,
  // sd(a) = rms·sqrt(6·a·(1 − a)) at a = (i + 1) / (length + 1) (the RMS over the gap is kept);
  // false: the same 1σ on every gap frame.
  bool bridge_shape = true;
  // The best single predictor is used alone only when its measured MSE is below this fraction
  // of the inverse-variance mix's; otherwise the mix (a hedge against a lucky leave-out).
  double clear_win_ratio = 0.7;
  // With no leave-out evidence at all (no room even for a shortened pseudo gap), the first of
  // these that serves the gap fills it (measured on the first 2.2 s of the shared trials, and the
  // pooled ranking on the whole trials, docs/accuracy-fusion.md "Short trials"); the subspace
  // smoother's estimate is kept where it is the choice. `published` is the paper's method
  // (PublishedPredictor, passed to fuse_gap; skipped when none is). Otherwise the 1σ² is
  // prior_disagreement_factor × the mean per-axis squared distance of the choice from the
  // nearest other predictor serving the gap (calibrated on held-out trials with every gap forced
  // onto this path; at least the choice's own spread), or, where no other predictor serves, the
  // choice's own spread × prior_sd_scale².
  std::vector<PriorCandidate> prior_order{PriorCandidate::exemplar, PriorCandidate::published,
                                          PriorCandidate::relational, PriorCandidate::subspace};
  // Where the published method would fill such a gap and the relational fill serves it too, the
  // gap's frames can be hidden on up to this many other markers observed through them (proxies,
  // one at a time), both measured there, and the one with the smaller summed error fill the gap.
  // Off by default: better pooled, but it chose the relational fill where the published method
  // was better often enough to lose to it on a held-out trial (docs/accuracy-fusion.md).
  int proxy_markers = 0;
  double prior_disagreement_factor = 0.3;
  double prior_sd_scale = 4.0;
  // With three or more predictors serving a gap, their disagreement on it adds an estimate of
  // each one's error there to the leave-out evidence (see fuse_gap).
  bool disagreement_evidence = true;
  // The measured mean squared error of these predictors is multiplied by the factor when
  // choosing and weighting (not for the reported 1σ): a prior for evidence from few pseudo
  // gaps, from the errors pooled over the shared trials (docs/accuracy-fusion.md).
  std::vector<std::pair<PredictorBits, double>> prior_error_factor{{predictor_subspace, 3.0},
                                                                   {predictor_relational, 3.0}};
  // Predictors weighted at least this much in an inverse-variance mix are named in its bits.
  double min_named_weight = 0.05;
  // The subspace smoother runs only over windows around the gaps (and, on the leave-out copy,
  // the pseudo gaps) reaching this many complete frames beyond them (SubspacePredictor).
  Eigen::Index smoothing_margin_frames = 8;
};

// Leave-out simulation plan for a set of gaps. A gap's pseudo gaps hide, over the same number
// of frames, every marker missing throughout that gap (so a two-marker gap is simulated as a
// two-marker gap) where all of them are observed, with an observed frame on each side; pseudo
// gaps of one marker never touch each other.
struct LeaveOutPlan {
  FrameMatrix frames;  // the trial with every pseudo gap hidden as well
  // Per gap given (same order): same marker, same length (or shorter, see min_pseudo_fraction).
  std::vector<std::vector<Gap>> pseudo;
};

LeaveOutPlan plan_leave_out(const FrameMatrix& frames, const std::vector<Gap>& gaps,
                            const FusionOptions& options);

// The published method's and the relational fill's summed squared errors over a gap's frames
// hidden on other markers (FusionOptions::proxy_markers); std::nullopt where no proxy fits.
struct ProxyErrors {
  double published = 0.0;
  double relational = 0.0;
  int proxies = 0;
};
using ProxyEvidence = std::function<std::optional<ProxyErrors>(const Gap&)>;

struct FusedGap {
  GapPositions positions;                    // length × 3
  Vector sd;                                 // length: per-axis 1σ from the measured error
  std::uint8_t predictors = predictor_none;  // PredictorBits of what contributed
  double measured_rms = 0.0;  // per-axis RMS error of the chosen combination on the pseudo gaps
  bool shortened = false;     // measured on pseudo gaps shorter than the gap
};

// Fuses the predictions of `predictors` (built on the trial; null entries are skipped) for
// `gap`, by the errors the same predictors (`pseudo_predictors`, same order, built on the plan's
// frames) make on the gap's pseudo gaps, measured against `truth` (the trial). Candidates are
// each single predictor and the inverse-variance mix (weights 1 / measured MSE) of all that
// serve the gap; the best single one is used when it clearly wins (clear_win_ratio), else the
// mix. The
// reported 1σ is sd_scale × that measured per-axis RMS error (shortened pseudo gaps scaled by
// FusionOptions::sd_length_exponent), raised to the mean error the predictors' disagreement on
// the gap itself implies when that is larger (shaped over the gap, see
// FusionOptions::bridge_shape). Without evidence, FusionOptions::prior_order chooses, where
// `published` (the published method, may be null) is asked only when its turn comes; `proxy`
// (may be null) then decides between it and the relational fill.
// std::nullopt when no predictor serves the gap, or the prior order keeps the subspace
// smoother.
std::optional<FusedGap> fuse_gap(const Gap& gap, const std::vector<Gap>& pseudo,
                                 const FrameMatrix& truth, const PredictorSet& predictors,
                                 const PredictorSet& pseudo_predictors,
                                 const FusionOptions& options,
                                 const GapPredictor* published = nullptr,
                                 const ProxyEvidence* proxy = nullptr);

}  // namespace markerfill::engine
