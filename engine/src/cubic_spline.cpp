#include "markerfill/engine/cubic_spline.hpp"

#include <cstddef>
#include <limits>
#include <vector>

namespace markerfill::engine {
namespace {

// Second derivatives M_i of the interpolating spline at knots x (ascending, distinct) with values
// y. Interior rows are the C2 continuity equations
//   h_{i-1} M_{i-1} + 2 (h_{i-1} + h_i) M_i + h_i M_{i+1} = 6 (d_i - d_{i-1}),
// with h_i = x_{i+1} - x_i and d_i = (y_{i+1} - y_i) / h_i. The not-a-knot conditions
//   (M_1 - M_0) / h_0 = (M_2 - M_1) / h_1   and the mirror image at the right end
// are used to eliminate M_0 and M_{n-1}, which keeps the system for M_1 .. M_{n-2} tridiagonal
// and strictly diagonally dominant, so the Thomas algorithm needs no pivoting.
std::vector<double> spline_second_derivatives(const std::vector<double>& x,
                                              const std::vector<double>& y) {
  const std::size_t n = x.size();
  std::vector<double> second(n, 0.0);
  if (n < 3) return second;  // constant or straight line
  if (n == 3) {
    // Not-a-knot with three knots is the interpolating parabola: M = 2 f[x0, x1, x2].
    const double d0 = (y[1] - y[0]) / (x[1] - x[0]);
    const double d1 = (y[2] - y[1]) / (x[2] - x[1]);
    const double curvature = 2.0 * (d1 - d0) / (x[2] - x[0]);
    second.assign(n, curvature);
    return second;
  }

  // One buffer holding h, d (n - 1 each) and the four tridiagonal rows (n - 2 each).
  const std::size_t m = n - 2;
  std::vector<double> buffer(2 * (n - 1) + 4 * m);
  double* const h = buffer.data();
  double* const d = h + (n - 1);
  double* const lower = d + (n - 1);
  double* const diag = lower + m;
  double* const upper = diag + m;
  double* const rhs = upper + m;
  for (std::size_t i = 0; i + 1 < n; ++i) {
    h[i] = x[i + 1] - x[i];
    d[i] = (y[i + 1] - y[i]) / h[i];
  }

  // Unknowns M_1 .. M_{n-2}; row k of the system is the equation for knot k + 1.
  for (std::size_t k = 0; k < m; ++k) {
    lower[k] = h[k];
    diag[k] = 2.0 * (h[k] + h[k + 1]);
    upper[k] = h[k + 1];
    rhs[k] = 6.0 * (d[k + 1] - d[k]);
  }
  // Left end: M_0 = ((h0 + h1) M_1 - h0 M_2) / h1, substituted into row 0 and scaled by h1
  // (lower[0] then multiplies nothing). Right end: M_{n-1} = ((a + b) M_{n-2} - b M_{n-3}) / a
  // with a = h_{n-3}, b = h_{n-2}, substituted into row m - 1 and scaled by a.
  const double h0 = h[0];
  const double h1 = h[1];
  const double a = h[n - 3];
  const double b = h[n - 2];
  diag[0] = (h0 + h1) * (h0 + 2.0 * h1);
  upper[0] = (h1 - h0) * (h1 + h0);
  rhs[0] *= h1;
  lower[m - 1] = (a - b) * (a + b);
  diag[m - 1] = (a + b) * (2.0 * a + b);
  rhs[m - 1] *= a;

  // Thomas algorithm: forward elimination, back substitution into second[1 .. n-2].
  for (std::size_t k = 1; k < m; ++k) {
    const double factor = lower[k] / diag[k - 1];
    diag[k] -= factor * upper[k - 1];
    rhs[k] -= factor * rhs[k - 1];
  }
  second[m] = rhs[m - 1] / diag[m - 1];
  for (std::size_t k = m - 1; k-- > 0;) {
    second[k + 1] = (rhs[k] - upper[k] * second[k + 2]) / diag[k];
  }
  second.front() = ((h0 + h1) * second[1] - h0 * second[2]) / h1;
  second.back() = ((a + b) * second[n - 2] - b * second[n - 3]) / a;
  return second;
}

}  // namespace

FrameMatrix fill_cubic_spline(const FrameMatrix& frames) {
  FrameMatrix result = frames;
  const std::ptrdiff_t frame_count = frames.rows();
  const std::ptrdiff_t marker_count = frames.cols() / 3;

  for (std::ptrdiff_t marker = 0; marker < marker_count; ++marker) {
    std::vector<std::ptrdiff_t> knots;
    for (std::ptrdiff_t frame = 0; frame < frame_count; ++frame) {
      if (marker_observed(frames, frame, marker)) {
        knots.push_back(frame);
      } else {
        result.block<1, 3>(frame, 3 * marker).setConstant(std::numeric_limits<double>::quiet_NaN());
      }
    }
    if (knots.empty()) continue;
    const std::ptrdiff_t first = knots.front();
    const std::ptrdiff_t last = knots.back();

    std::vector<double> x(knots.size());
    for (std::size_t i = 0; i < knots.size(); ++i) x[i] = static_cast<double>(knots[i]);
    std::vector<double> y(knots.size());

    for (std::ptrdiff_t axis = 0; axis < 3; ++axis) {
      const std::ptrdiff_t col = 3 * marker + axis;
      for (std::ptrdiff_t frame = 0; frame < first; ++frame)
        result(frame, col) = frames(first, col);
      for (std::ptrdiff_t frame = last + 1; frame < frame_count; ++frame) {
        result(frame, col) = frames(last, col);
      }

      bool has_interior_gap = false;
      for (std::size_t i = 0; i < knots.size(); ++i) {
        y[i] = frames(knots[i], col);
        if (i > 0 && knots[i] - knots[i - 1] > 1) has_interior_gap = true;
      }
      if (!has_interior_gap) continue;

      const std::vector<double> second = spline_second_derivatives(x, y);
      for (std::size_t i = 0; i + 1 < knots.size(); ++i) {
        if (knots[i + 1] - knots[i] < 2) continue;
        const double h = x[i + 1] - x[i];
        // S(t) = M_i (x_{i+1}-t)^3/(6h) + M_{i+1} (t-x_i)^3/(6h)
        //        + (y_i/h - M_i h/6) (x_{i+1}-t) + (y_{i+1}/h - M_{i+1} h/6) (t-x_i)
        for (std::ptrdiff_t frame = knots[i] + 1; frame < knots[i + 1]; ++frame) {
          const double a = x[i + 1] - static_cast<double>(frame);
          const double b = static_cast<double>(frame) - x[i];
          result(frame, col) = (second[i] * a * a * a + second[i + 1] * b * b * b) / (6.0 * h) +
                               (y[i] / h - second[i] * h / 6.0) * a +
                               (y[i + 1] / h - second[i + 1] * h / 6.0) * b;
        }
      }
    }
  }
  return result;
}

}  // namespace markerfill::engine
