#pragma once

#include <optional>
#include <stdexcept>
#include <string>

#include "markerfill/app/fill_request.hpp"

// Where Python keyword arguments become the use-case layer's request (app::FillRequest, the
// same type the `markerfill fill` flags fill), so `markerfill.fill` and `markerfill fill`
// cannot drift apart.
namespace markerfill::python {

// The CLI's one-line message with each command-line flag it names ("--max-gap") spelled as the
// Python argument of the same meaning ("max_gap_s"), so Python users read their own names.
std::string python_message(const std::string& cli_message);

// A bad argument or a failed read / write; `what()` is the CLI's one-line message without the
// "markerfill fill: " prefix, flags named as Python arguments. Raised as markerfill.Error (a
// ValueError).
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message) : std::runtime_error(python_message(message)) {}
};

// Millimetres per unit of `units` ("" = mm assumed, as the CLI does for CSV files); throws
// Error with the CLI's message for an unknown unit. `source` names the data in that message.
double millimetres_per_unit_or_throw(const std::string& units, const std::string& source);

// The validated request of the `markerfill fill` flags of the same names ("" = the default
// method); throws Error with the one-line message of FillRequest::validate.
app::FillPlan fill_plan(std::optional<long> lag, std::optional<long> warmup,
                        std::optional<double> tol, std::optional<long> rank, double sigma_r,
                        const std::string& training, const std::string& process_noise,
                        bool model_estimate, bool no_refit, const std::string& method,
                        std::optional<double> max_gap_s = std::nullopt,
                        std::optional<std::string> edges = std::nullopt);

}  // namespace markerfill::python
