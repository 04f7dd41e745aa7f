#pragma once

#include <memory>
#include <optional>
#include <stdexcept>
#include <string>

#include "fill_command.hpp"
#include "markerfill/engine/offline_filler.hpp"
#include "markerfill/engine/streaming_filler.hpp"
#include "markerfill/engine/types.hpp"

// The one place where the Python package meets the CLI's fill code: keyword arguments become
// the `markerfill fill` flags (clients::FillArgs) and run through the same functions the CLI
// calls, so `markerfill.fill` and `markerfill fill` cannot drift apart.
namespace markerfill::python {

// A bad argument or a failed read / write; `what()` is the CLI's one-line message without the
// "markerfill fill: " prefix. Raised in Python as markerfill.Error (a ValueError).
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Millimetres per unit of `units` ("" = mm assumed, as the CLI does for CSV files); throws
// Error with the CLI's message for an unknown unit. `source` names the data in that message.
double millimetres_per_unit_or_throw(const std::string& units, const std::string& source);

// The FillArgs of the `markerfill fill` flags of the same names ("" = the default method).
clients::FillArgs make_fill_args(std::optional<long> lag, std::optional<long> warmup,
                                 std::optional<double> tol, std::optional<long> rank,
                                 double sigma_r, const std::string& training,
                                 const std::string& process_noise, bool model_estimate,
                                 bool no_refit, const std::string& method);

// Checks the flags as CLI11 and model_options_from do and returns the engine model options.
engine::ModelOptions checked_model_options(const clients::FillArgs& args);

struct FillOutput {
  engine::FillResult result;  // positions and sd in the input's unit
  engine::FillReport report;
};

// `markerfill fill` on positions (frames × 3·markers) in `units` (read in place): scaled to mm,
// run_fill (the offline fill, or the streaming computation when args.lag_frames is set), scaled
// back.
FillOutput fill(const Eigen::Ref<const engine::FrameMatrix>& positions, double rate_hz,
                const std::string& units, const clients::FillArgs& args);

// The StreamingOptions `markerfill fill --lag` (and markerfilld) use for a stream of this rate.
engine::StreamingOptions streaming_options(double rate_hz, const clients::FillArgs& args);

}  // namespace markerfill::python
