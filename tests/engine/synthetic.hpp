#pragma once

#include <Eigen/Geometry>
#include <cmath>
#include <random>
#include <vector>

#include "markerfill/engine/types.hpp"

namespace markerfill::engine::testing {

// Low-rank marker motion: y_t = mean + A z_t + noise, z_t smooth (sums of sinusoids), so the
// true subspace has dimension `rank` and frame-to-frame motion is slow next to the spread.
inline FrameMatrix low_rank_motion(Eigen::Index frames, Eigen::Index markers, Eigen::Index rank,
                                   double noise_sd, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  const Eigen::Index D = 3 * markers;
  Matrix A(D, rank);
  for (Eigen::Index i = 0; i < D; ++i) {
    for (Eigen::Index j = 0; j < rank; ++j) A(i, j) = 50.0 * normal(rng);
  }
  Vector mean(D);
  for (Eigen::Index i = 0; i < D; ++i) mean(i) = 500.0 * normal(rng);
  Matrix freq(rank, 3);
  Matrix phase(rank, 3);
  for (Eigen::Index j = 0; j < rank; ++j) {
    for (int h = 0; h < 3; ++h) {
      freq(j, h) = 0.002 + 0.02 * uniform(rng);
      phase(j, h) = 6.28318 * uniform(rng);
    }
  }
  FrameMatrix y(frames, D);
  for (Eigen::Index t = 0; t < frames; ++t) {
    Vector z(rank);
    for (Eigen::Index j = 0; j < rank; ++j) {
      z(j) = 0.0;
      for (int h = 0; h < 3; ++h)
        z(j) += std::sin(6.28318 * freq(j, h) * static_cast<double>(t) + phase(j, h));
    }
    Vector row = mean + A * z;
    for (Eigen::Index i = 0; i < D; ++i) row(i) += noise_sd * normal(rng);
    y.row(t) = row.transpose();
  }
  return y;
}

// Hides marker `marker` for frames [start, start + length).
inline void punch_gap(FrameMatrix& y, Eigen::Index marker, Eigen::Index start,
                      Eigen::Index length) {
  for (Eigen::Index t = start; t < start + length && t < y.rows(); ++t) {
    y.row(t).segment(3 * marker, 3).setConstant(std::nan(""));
  }
}

// A rigid cluster of `cluster` markers (offsets up to ~150 mm) moving with a smooth rigid
// motion, plus `free` markers moving independently (random walks).
inline FrameMatrix rigid_cluster(Eigen::Index frames, Eigen::Index cluster, Eigen::Index free,
                                 unsigned seed, bool translation_only = false) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::vector<Eigen::Vector3d> body(static_cast<std::size_t>(cluster));
  for (Eigen::Vector3d& p : body) p = 80.0 * Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
  const Eigen::Vector3d axis = Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
  const Eigen::Vector3d axis2 = Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
  FrameMatrix y(frames, 3 * (cluster + free));
  std::vector<Eigen::Vector3d> walkers(static_cast<std::size_t>(free));
  for (Eigen::Vector3d& w : walkers)
    w = 300.0 * Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
  for (Eigen::Index t = 0; t < frames; ++t) {
    const double s = static_cast<double>(t);
    Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
    if (!translation_only) {
      R = (Eigen::AngleAxisd(0.9 * std::sin(0.013 * s), axis) *
           Eigen::AngleAxisd(0.5 * std::cos(0.021 * s), axis2))
              .toRotationMatrix();
    }
    const Eigen::Vector3d c(400.0 * std::sin(0.007 * s), 200.0 * std::cos(0.011 * s), 3.0 * s);
    for (Eigen::Index k = 0; k < cluster; ++k) {
      y.row(t).segment<3>(3 * k) = (R * body[static_cast<std::size_t>(k)] + c).transpose();
    }
    for (Eigen::Index k = 0; k < free; ++k) {
      Eigen::Vector3d& w = walkers[static_cast<std::size_t>(k)];
      w += 5.0 * Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
      y.row(t).segment<3>(3 * (cluster + k)) = w.transpose();
    }
  }
  return y;
}

// An articulated body: a rigid trunk of 4 markers moving rigidly through space, a single marker
// on a limb hinged to it, and a second limb of 4 markers on another hinge whose angle follows
// the first limb's (coupled joints, as in gait). The joint angle is periodic with `period`
// frames. The single limb marker has no rigid neighbour: only the pose of the rest tells where
// it is. Marker 4 is that marker.
inline FrameMatrix articulated(Eigen::Index frames, double period, unsigned seed,
                               double noise_mm = 0.0) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  const auto random_vector = [&](double scale) {
    return Eigen::Vector3d(scale * normal(rng), scale * normal(rng), scale * normal(rng));
  };
  std::vector<Eigen::Vector3d> trunk(4);
  for (Eigen::Vector3d& p : trunk) p = random_vector(80.0);
  const Eigen::Vector3d hinge1 = random_vector(100.0);
  const Eigen::Vector3d hinge2 = random_vector(100.0);
  const Eigen::Vector3d axis1 = random_vector(1.0).normalized();
  const Eigen::Vector3d axis2 = random_vector(1.0).normalized();
  const Eigen::Vector3d limb1 = random_vector(150.0);
  std::vector<Eigen::Vector3d> limb2(4);
  for (Eigen::Vector3d& p : limb2) p = random_vector(120.0);
  const Eigen::Vector3d turn = random_vector(1.0).normalized();
  const double phase =
      2.0 * 3.14159265358979323846 * std::uniform_real_distribution<double>(0.0, 1.0)(rng);
  FrameMatrix y(frames, 3 * 9);
  for (Eigen::Index t = 0; t < frames; ++t) {
    const double s = static_cast<double>(t);
    const double theta = 0.9 * std::sin(2.0 * 3.14159265358979323846 * s / period + phase);
    const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7 * std::sin(0.011 * s), turn).toRotationMatrix();
    const Eigen::Vector3d c(500.0 * std::sin(0.004 * s), 300.0 * std::cos(0.006 * s), 2.0 * s);
    const auto put = [&](Eigen::Index k, const Eigen::Vector3d& local) {
      Eigen::Vector3d p = R * local + c;
      if (noise_mm > 0.0) p += random_vector(noise_mm);
      y.row(t).segment<3>(3 * k) = p.transpose();
    };
    for (Eigen::Index k = 0; k < 4; ++k) put(k, trunk[static_cast<std::size_t>(k)]);
    put(4, hinge1 + Eigen::AngleAxisd(theta, axis1) * limb1);
    for (Eigen::Index k = 0; k < 4; ++k) {
      put(5 + k,
          hinge2 + Eigen::AngleAxisd(0.8 * theta, axis2) * limb2[static_cast<std::size_t>(k)]);
    }
  }
  return y;
}

}  // namespace markerfill::engine::testing
