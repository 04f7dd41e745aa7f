// markerfill._core: numpy bindings of formats/, the fill (through fill_adapter), the streaming
// filler, evaluate and the protocol encoders. The documented API is the Python package
// (python/markerfill/__init__.py); these functions are its implementation.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <tuple>
#include <type_traits>
#include <utility>
#include <vector>

#include "fill_adapter.hpp"
#include "markerfill/app/evaluation.hpp"
#include "markerfill/app/fill.hpp"
#include "markerfill/formats/c3d_reader.hpp"
#include "markerfill/formats/trial_io.hpp"
#include "markerfill/protocol/end_of_stream.hpp"
#include "markerfill/protocol/frame.hpp"
#include "markerfill/protocol/metadata.hpp"
#include "markerfill/protocol/status.hpp"

namespace py = pybind11;

namespace markerfill::python {
namespace {

using engine::FrameMatrix;

// Hands a container to numpy without copying: the array's base owns it. Row-major `shape`.
template <class Element, class Container>
py::array owned_array(Container&& container, std::vector<py::ssize_t> shape) {
  using Owned = std::decay_t<Container>;
  std::vector<py::ssize_t> strides(shape.size());
  py::ssize_t stride = static_cast<py::ssize_t>(sizeof(Element));
  for (std::size_t i = shape.size(); i-- > 0;) {
    strides[i] = stride;
    stride *= shape[i];
  }
  auto* owned = new Owned(std::forward<Container>(container));
  py::capsule base(owned, [](void* p) { delete static_cast<Owned*>(p); });
  return py::array(py::dtype::of<Element>(), std::move(shape), std::move(strides),
                   reinterpret_cast<Element*>(owned->data()), base);
}

// frames × 3·markers → (frames, markers, 3).
py::array positions_array(FrameMatrix&& m) {
  const py::ssize_t frames = m.rows();
  const py::ssize_t markers = m.cols() / 3;
  return owned_array<double>(std::move(m), {frames, markers, 3});
}

py::array matrix_array(FrameMatrix&& m) {
  const py::ssize_t rows = m.rows();
  const py::ssize_t cols = m.cols();
  return owned_array<double>(std::move(m), {rows, cols});
}

py::array vector_array(engine::Vector&& v, std::vector<py::ssize_t> shape) {
  return owned_array<double>(std::move(v), std::move(shape));
}

py::array states_array(std::vector<engine::SampleState>&& states, py::ssize_t frames,
                       py::ssize_t markers) {
  static_assert(sizeof(engine::SampleState) == 1);
  return owned_array<std::uint8_t>(std::move(states), {frames, markers});
}

py::object bytes_array_or_none(std::vector<std::uint8_t>&& bytes, std::vector<py::ssize_t> shape) {
  if (bytes.empty()) return py::none();
  return owned_array<std::uint8_t>(std::move(bytes), std::move(shape));
}

using DoubleArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

std::string shape_text(const py::array& a) {
  std::string text = "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) {
    text += (i ? ", " : "") + std::to_string(a.shape(i));
  }
  return text + (a.ndim() == 1 ? ",)" : ")");
}

// (frames, markers, 3) → frames × 3·markers, copied (for Trial, which owns its positions).
void check_positions_shape(const DoubleArray& positions) {
  if (positions.ndim() != 3 || positions.shape(2) != 3) {
    throw Error("positions must be a (frames, markers, 3) array, got shape " +
                shape_text(positions));
  }
}

FrameMatrix frames_from(const DoubleArray& positions) {
  check_positions_shape(positions);
  const Eigen::Index frames = positions.shape(0);
  const Eigen::Index coordinates = 3 * positions.shape(1);
  return Eigen::Map<const FrameMatrix>(positions.data(), frames, coordinates);
}

// --- formats ---------------------------------------------------------------------------------

py::dict read_trial(const std::string& path, const std::string& fallback_units) {
  formats::ReadOptions options;
  options.fallback_units = fallback_units;
  std::optional<formats::Result<formats::Trial>> read;
  {
    py::gil_scoped_release release;
    read.emplace(formats::read_trial(path, options));
  }
  if (!*read) throw Error(read->error().message);
  formats::Trial trial = std::move(*read).value();
  const py::ssize_t frames = trial.frame_count();
  const py::ssize_t markers = trial.marker_count();
  py::dict out;
  out["labels"] = trial.labels;
  out["rate"] = trial.rate_hz;
  out["units"] = trial.units;
  out["first_frame"] = trial.first_frame;
  out["positions"] = positions_array(std::move(trial.positions));
  out["states"] = trial.states.empty()
                      ? py::object(py::none())
                      : py::object(states_array(std::move(trial.states), frames, markers));
  out["sd"] =
      trial.sd.size() == 0 ? py::object(py::none()) : py::object(matrix_array(std::move(trial.sd)));
  out["residuals"] = trial.residuals.size() == 0
                         ? py::object(py::none())
                         : py::object(matrix_array(std::move(trial.residuals)));
  out["residual_step"] = trial.residual_step;
  out["descriptions"] = trial.descriptions;
  out["source_format"] = trial.source_format;
  out["c3d_source"] =
      trial.c3d_source
          ? py::object(py::bytes(reinterpret_cast<const char*>(trial.c3d_source->data()),
                                 trial.c3d_source->size()))
          : py::object(py::none());
  return out;
}

FrameMatrix per_marker_matrix(const py::object& values, Eigen::Index frames, Eigen::Index markers,
                              const char* name) {
  if (values.is_none()) return {};
  const DoubleArray a = py::cast<DoubleArray>(values);
  if (a.ndim() != 2 || a.shape(0) != frames || a.shape(1) != markers) {
    throw Error(std::string(name) + " must be a (" + std::to_string(frames) + ", " +
                std::to_string(markers) + ") array, got shape " + shape_text(a));
  }
  return Eigen::Map<const FrameMatrix>(a.data(), frames, markers);
}

void write_trial(const std::string& path, const std::vector<std::string>& labels, double rate_hz,
                 const std::string& units, std::int64_t first_frame, const DoubleArray& positions,
                 const py::object& states, const py::object& sd, const py::object& residuals,
                 double residual_step, const std::vector<std::string>& descriptions,
                 const std::string& source_format, const py::object& c3d_source) {
  formats::Trial trial;
  trial.labels = labels;
  trial.rate_hz = rate_hz;
  trial.units = units;
  trial.first_frame = first_frame;
  trial.positions = frames_from(positions);
  const Eigen::Index frames = trial.positions.rows();
  const Eigen::Index markers = trial.positions.cols() / 3;
  if (!states.is_none()) {
    using StateArray = py::array_t<std::uint8_t, py::array::c_style | py::array::forcecast>;
    const StateArray s = py::cast<StateArray>(states);
    if (s.ndim() != 2 || s.shape(0) != frames || s.shape(1) != markers) {
      throw Error("states must be a (" + std::to_string(frames) + ", " + std::to_string(markers) +
                  ") array, got shape " + shape_text(s));
    }
    trial.states.resize(static_cast<std::size_t>(s.size()));
    for (py::ssize_t i = 0; i < s.size(); ++i) {
      const std::uint8_t value = s.data()[i];
      if (value > static_cast<std::uint8_t>(engine::SampleState::missing)) {
        throw Error("states holds " + std::to_string(value) + ", not a SampleState (0..4)");
      }
      trial.states[static_cast<std::size_t>(i)] = static_cast<engine::SampleState>(value);
    }
  }
  trial.sd = per_marker_matrix(sd, frames, markers, "sd");
  trial.residuals = per_marker_matrix(residuals, frames, markers, "residuals");
  trial.residual_step = residual_step;
  trial.descriptions = descriptions;
  trial.source_format = source_format;
  if (!c3d_source.is_none()) {
    const std::string bytes = py::cast<py::bytes>(c3d_source);
    trial.c3d_source =
        std::make_shared<const std::vector<std::uint8_t>>(bytes.begin(), bytes.end());
  }
  if (const Expected<void, markerfill::Error> shape = formats::check_shape(trial); !shape) {
    throw Error(path + ": " + shape.error().message);
  }
  std::optional<formats::Result<void>> written;
  {
    py::gil_scoped_release release;
    written.emplace(formats::write_trial(path, trial));
  }
  if (!*written) throw Error(written->error().message);
}

py::dict c3d_contents(const py::bytes& source) {
  const std::string bytes = source;
  const auto* data = reinterpret_cast<const std::uint8_t*>(bytes.data());
  formats::Result<formats::C3dContents> read =
      formats::c3d_contents(std::span<const std::uint8_t>(data, bytes.size()), "c3d_source");
  if (!read) throw Error(read.error().message);
  formats::C3dContents contents = std::move(read).value();
  py::dict out;
  out["parameter_section"] =
      py::bytes(reinterpret_cast<const char*>(contents.parameter_section.data()),
                contents.parameter_section.size());
  out["analog"] = matrix_array(std::move(contents.analog));
  out["analog_labels"] = contents.analog_labels;
  out["analog_rate"] = contents.analog_rate_hz;
  py::list events;
  for (const formats::C3dEvent& event : contents.events) {
    events.append(py::make_tuple(event.context, event.label, event.time_s));
  }
  out["events"] = events;
  return out;
}

// --- fill ------------------------------------------------------------------------------------

py::dict report_dict(const engine::FillReport& report) {
  py::dict out;
  out["rank"] = report.model ? py::object(py::int_(report.model->rank())) : py::object(py::none());
  out["training_source"] =
      report.model ? py::object(py::str(report.model->training_source)) : py::object(py::none());
  out["filled_samples"] = report.filled_samples;
  out["unfillable_samples"] = report.unfillable_samples;
  out["coasted_frames"] = report.coasted_frames;
  out["tolerance"] = report.tolerance;
  return out;
}

py::dict fill_array(const DoubleArray& positions, double rate_hz, const std::string& units,
                    std::optional<long> lag, std::optional<long> warmup, std::optional<double> tol,
                    std::optional<long> rank, double sigma_r, const std::string& training,
                    const std::string& process_noise, bool model_estimate, bool no_refit,
                    const std::string& method, std::optional<double> max_gap_s,
                    std::optional<std::string> edges) {
  const app::FillPlan plan =
      fill_plan(lag, warmup, tol, rank, sigma_r, training, process_noise, model_estimate, no_refit,
                method, max_gap_s, std::move(edges));
  check_positions_shape(positions);
  // Read in place: the only copy is the conversion to mm, as in `markerfill fill`.
  const Eigen::Map<const FrameMatrix> frames(positions.data(), positions.shape(0),
                                             3 * positions.shape(1));
  std::optional<Expected<app::ScaledFill, markerfill::Error>> out;
  {
    py::gil_scoped_release release;
    out.emplace(app::fill_positions(frames, rate_hz, units, plan, "positions"));
  }
  if (!*out) throw Error(out->error().message);
  engine::FillResult& result = (*out)->result;
  const py::ssize_t t = result.frame_count();
  const py::ssize_t n = result.marker_count();
  py::dict d;
  py::dict report = report_dict((*out)->report);
  // The gap policy's choices and what it left missing, in the summary line's terms.
  const engine::GapPolicyCounts& left = (*out)->gap_policy;
  report["edges"] =
      plan.gap_policy_applies
          ? py::object(py::str(plan.edges == engine::EdgeGaps::fill ? "fill" : "leave"))
          : py::object(py::none());
  report["max_gap_s"] = plan.request.max_gap_s ? py::object(py::float_(*plan.request.max_gap_s))
                                               : py::object(py::none());
  report["left_missing_samples"] = left.total();
  report["edge_gap_samples"] = left.edge_gap_samples;
  report["long_gap_samples"] = left.long_gap_samples;
  report["empty_frame_samples"] = left.empty_frame_samples;
  d["report"] = report;
  d["predictors"] = bytes_array_or_none(std::move(result.predictors), {t, n});
  d["states"] = states_array(std::move(result.states), t, n);
  d["sd"] = matrix_array(std::move(result.sd));
  d["positions"] = positions_array(std::move(result.positions));
  return d;
}

// --- streaming -------------------------------------------------------------------------------

struct StreamFrameView {
  std::int64_t index = 0;
  py::object positions;   // (markers, 3)
  py::object states;      // (markers,) uint8 SampleState
  py::object sd;          // (markers,)
  py::object predictors;  // (markers,) uint8 PredictorBits, or None
  bool warming_up = false;
  bool local_fill = false;
  std::uint32_t model_version = 0;
};

class PyStreamingFiller {
 public:
  PyStreamingFiller(long markers, double rate_hz, const std::string& units, long lag,
                    std::optional<long> warmup, std::optional<double> tol, std::optional<long> rank,
                    double sigma_r, const std::string& training, const std::string& process_noise,
                    bool model_estimate, bool no_refit, const std::string& method)
      : markers_(markers) {
    if (markers <= 0) throw Error("markers must be > 0");
    const app::FillPlan plan = fill_plan(lag, warmup, tol, rank, sigma_r, training, process_noise,
                                         model_estimate, no_refit, method);
    mm_per_unit_ = millimetres_per_unit_or_throw(units, "positions");
    filler_ = std::make_unique<engine::StreamingFiller>(3 * markers,
                                                        app::streaming_options(plan, rate_hz));
  }

  py::tuple push(const DoubleArray& frame) {
    if (frame.ndim() != 2 || frame.shape(0) != markers_ || frame.shape(1) != 3) {
      throw Error("frame must be a (" + std::to_string(markers_) + ", 3) array, got shape " +
                  shape_text(frame));
    }
    const engine::Vector frame_mm =
        Eigen::Map<const engine::Vector>(frame.data(), 3 * markers_) * mm_per_unit_;
    std::vector<engine::StreamFrame> smoothed;
    std::optional<engine::StreamFrame> live;
    {
      py::gil_scoped_release release;  // the first model is fitted inside a push
      live.emplace(filler_->push(frame_mm, smoothed));
    }
    return py::make_tuple(view(std::move(*live)), views(std::move(smoothed)));
  }

  py::list flush() {
    std::vector<engine::StreamFrame> smoothed;
    {
      py::gil_scoped_release release;
      filler_->flush(smoothed);
    }
    return views(std::move(smoothed));
  }

  [[nodiscard]] std::int64_t frames_pushed() const { return filler_->frames_pushed(); }
  [[nodiscard]] py::object rank() const {
    return filler_->model() ? py::object(py::int_(filler_->model()->rank())) : py::none();
  }
  [[nodiscard]] std::uint32_t refits() const { return filler_->refits(); }
  [[nodiscard]] long lag() const { return static_cast<long>(filler_->options().lag_frames); }
  [[nodiscard]] long warmup() const { return static_cast<long>(filler_->options().warmup_frames); }

 private:
  StreamFrameView view(engine::StreamFrame&& f) const {
    StreamFrameView v;
    v.index = f.index;
    const py::ssize_t n = markers_;
    f.positions /= mm_per_unit_;
    f.sd /= mm_per_unit_;
    v.positions = vector_array(std::move(f.positions), {n, 3});
    v.sd = vector_array(std::move(f.sd), {n});
    v.states = owned_array<std::uint8_t>(std::move(f.states), {n});
    v.predictors = bytes_array_or_none(std::move(f.predictors), {n});
    v.warming_up = f.warming_up;
    v.local_fill = f.local_fill;
    v.model_version = f.model_version;
    return v;
  }
  py::list views(std::vector<engine::StreamFrame>&& frames) const {
    py::list out;
    for (engine::StreamFrame& f : frames) out.append(view(std::move(f)));
    return out;
  }

  long markers_;
  double mm_per_unit_ = 1.0;
  std::unique_ptr<engine::StreamingFiller> filler_;
};

// --- evaluate --------------------------------------------------------------------------------

py::object optional_fraction(double value) {
  return value < 0.0 ? py::object(py::none()) : py::object(py::float_(value));
}

py::list evaluate(
    const std::vector<std::tuple<std::string, DoubleArray, double, std::string>>& trials,
    const std::string& gaps, const std::string& markers, long repeats, std::uint64_t seed,
    const std::string& methods, long gaps_per_trial) {
  app::EvaluationConfig config;
  config.repeats = repeats;
  config.seed = seed;
  config.gaps_per_trial = static_cast<std::size_t>(std::max(0L, gaps_per_trial));
  for (const Expected<void, markerfill::Error>& parsed :
       {app::parse_gap_lengths(gaps, config.gaps), app::parse_marker_specs(markers, config.markers),
        app::parse_method_list(methods, config.methods)}) {
    if (!parsed) throw Error(parsed.error().message);
  }
  if (repeats <= 0) throw Error("--repeats must be > 0");
  std::vector<app::EvaluationTrial> inputs;
  for (const auto& [name, positions, rate_hz, units] : trials) {
    app::EvaluationTrial trial;
    trial.name = name;
    trial.frames_mm = frames_from(positions) * millimetres_per_unit_or_throw(units, name);
    trial.rate_hz = rate_hz;
    inputs.push_back(std::move(trial));
  }
  std::optional<app::EvaluationReport> report;
  {
    py::gil_scoped_release release;
    report.emplace(app::run_evaluation(inputs, config));
  }
  py::list records;
  for (const app::ConditionResult& condition : report->conditions) {
    for (std::size_t i = 0; i < report->methods.size() && i < condition.methods.size(); ++i) {
      const app::ErrorSummary& s = condition.methods[i];
      py::dict r;
      r["gap"] = condition.gap_label;
      r["markers"] = condition.markers_label;
      r["method"] = report->methods[i];
      r["gaps"] = condition.gaps;
      r["mean_gap_frames"] = condition.mean_gap_frames;
      r["mean_gap_s"] = condition.mean_gap_s;
      const bool any = s.samples > 0;
      const auto value_or_none = [any](double v) {
        return any ? py::object(py::float_(v)) : py::object(py::none());
      };
      r["samples"] = s.samples;
      r["unfilled"] = s.unfilled;
      r["mean_mm"] = value_or_none(s.mean_mm);
      r["rmse_mm"] = value_or_none(s.rmse_mm);
      r["p95_mm"] = value_or_none(s.p95_mm);
      r["max_mm"] = value_or_none(s.max_mm);
      r["within_1sd"] = optional_fraction(s.coverage_1sd);
      r["within_2sd"] = optional_fraction(s.coverage_2sd);
      r["sd_samples"] = s.sd_samples;
      records.append(r);
    }
  }
  py::list notes;
  for (const std::string& note : report->notes) notes.append(note);
  return py::make_tuple(records, notes);
}

// --- protocol encoders (for markerfill.Producer) ---------------------------------------------

py::bytes to_bytes(const std::vector<std::byte>& bytes) {
  return {reinterpret_cast<const char*>(bytes.data()), bytes.size()};
}

template <class Message>
py::bytes encoded(const Message& message) {
  std::vector<std::byte> bytes;
  if (protocol::EncodeStatus status = protocol::encode(message, bytes); !status) {
    throw Error(std::string("cannot encode: ") + protocol::to_string(status.error()));
  }
  return to_bytes(bytes);
}

py::bytes encode_frame(const std::string& stream, std::uint64_t sequence, std::int64_t source_frame,
                       std::int64_t capture_time_ns, std::uint32_t metadata_version,
                       const DoubleArray& positions_mm, const py::object& states) {
  if (positions_mm.ndim() != 2 || positions_mm.shape(1) != 3) {
    throw Error("frame must be a (markers, 3) array, got shape " + shape_text(positions_mm));
  }
  protocol::FrameMessage frame;
  frame.stream = stream;
  frame.sequence = sequence;
  frame.source_frame = source_frame;
  frame.capture_time_ns = capture_time_ns;
  frame.metadata_version = metadata_version;
  const std::size_t markers = static_cast<std::size_t>(positions_mm.shape(0));
  frame.positions_mm.resize(3 * markers);
  frame.states.resize(markers);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  // As markerfill replay: a marker with any non-finite coordinate is sent missing, all NaN.
  for (std::size_t m = 0; m < markers; ++m) {
    const double* xyz = positions_mm.data() + 3 * m;
    const bool observed = std::isfinite(xyz[0]) && std::isfinite(xyz[1]) && std::isfinite(xyz[2]);
    frame.states[m] = observed ? protocol::MarkerState::observed : protocol::MarkerState::missing;
    for (std::size_t axis = 0; axis < 3; ++axis) {
      frame.positions_mm[3 * m + axis] = observed ? xyz[axis] : nan;
    }
  }
  if (!states.is_none()) {  // wire MarkerState values, as the daemon's output frames carry
    const std::vector<std::uint8_t> given = py::cast<std::vector<std::uint8_t>>(states);
    if (given.size() != markers) throw Error("states must have one value per marker");
    for (std::size_t m = 0; m < markers; ++m) {
      frame.states[m] = static_cast<protocol::MarkerState>(given[m]);
    }
  }
  return encoded(frame);
}

py::bytes encode_metadata(const std::string& stream, std::uint32_t metadata_version,
                          const std::vector<std::string>& marker_names, double rate_hz,
                          const std::string& source) {
  protocol::MetadataMessage metadata;
  metadata.stream = stream;
  metadata.metadata_version = metadata_version;
  metadata.marker_names = marker_names;
  metadata.rate_hz = rate_hz;
  metadata.source = source;
  return encoded(metadata);
}

py::bytes encode_end_of_stream(const std::string& stream, std::uint64_t frame_count,
                               std::int64_t last_source_frame) {
  protocol::EndOfStreamMessage end;
  end.stream = stream;
  end.frame_count = frame_count;
  end.last_source_frame = last_source_frame;
  return encoded(end);
}

py::bytes encode_status(const std::string& stream, std::uint64_t session_id,
                        const std::string& message, const std::string& details_json) {
  protocol::StatusMessage status;
  status.stream = stream;
  status.session_id = session_id;
  status.message = message;
  status.details = nlohmann::json::parse(details_json, nullptr, false);
  if (!status.details.is_object()) throw Error("details must be a JSON object");
  return encoded(status);
}

}  // namespace
}  // namespace markerfill::python

PYBIND11_MODULE(_core, m) {
  using namespace markerfill::python;
  m.doc() = "markerfill's C++ core; use the functions of the markerfill package.";
  py::register_exception<Error>(m, "Error", PyExc_ValueError);
  m.attr("__version__") = MARKERFILL_VERSION;

  m.def("read_trial", &read_trial, py::arg("path"), py::arg("fallback_units") = "");
  m.def("write_trial", &write_trial, py::arg("path"), py::arg("labels"), py::arg("rate"),
        py::arg("units"), py::arg("first_frame"), py::arg("positions"), py::arg("states"),
        py::arg("sd"), py::arg("residuals"), py::arg("residual_step"), py::arg("descriptions"),
        py::arg("source_format"), py::arg("c3d_source") = py::none());
  m.def("c3d_contents", &c3d_contents, py::arg("c3d_source"));
  m.def("millimetres_per_unit",
        [](const std::string& units) { return millimetres_per_unit_or_throw(units, "units"); });

  m.def("fill", &fill_array, py::arg("positions"), py::arg("rate"), py::arg("units"),
        py::arg("lag"), py::arg("warmup"), py::arg("tol"), py::arg("rank"), py::arg("sigma_r"),
        py::arg("training"), py::arg("process_noise"), py::arg("model_estimate"),
        py::arg("no_refit"), py::arg("method"), py::arg("max_gap_s") = py::none(),
        py::arg("edges") = py::none());

  py::class_<StreamFrameView>(m, "StreamFrame",
                              "One output frame of StreamingFiller (live or smoothed).")
      .def_readonly("index", &StreamFrameView::index, "0-based frame number in the stream")
      .def_readonly("positions", &StreamFrameView::positions,
                    "(markers, 3) float64 in the filler's unit; NaN = no estimate")
      .def_readonly("states", &StreamFrameView::states, "(markers,) uint8, markerfill.State")
      .def_readonly("sd", &StreamFrameView::sd, "(markers,) 1-sigma of filled samples, else NaN")
      .def_readonly("predictors", &StreamFrameView::predictors,
                    "(markers,) uint8 predictor bits, or None when not recorded")
      .def_readonly("warming_up", &StreamFrameView::warming_up,
                    "no model yet: passed through unfilled")
      .def_readonly("local_fill", &StreamFrameView::local_fill,
                    "the subspace failed the residual test; filled by the local predictor")
      .def_readonly("model_version", &StreamFrameView::model_version, "0 = no model")
      .def("__repr__", [](const StreamFrameView& v) {
        return "<StreamFrame index=" + std::to_string(v.index) +
               (v.warming_up ? " warming_up" : "") +
               " model_version=" + std::to_string(v.model_version) + ">";
      });

  py::class_<PyStreamingFiller>(m, "StreamingFiller")
      .def(py::init<long, double, const std::string&, long, std::optional<long>,
                    std::optional<double>, std::optional<long>, double, const std::string&,
                    const std::string&, bool, bool, const std::string&>(),
           py::arg("markers"), py::arg("rate"), py::arg("units"), py::arg("lag"), py::arg("warmup"),
           py::arg("tol"), py::arg("rank"), py::arg("sigma_r"), py::arg("training"),
           py::arg("process_noise"), py::arg("model_estimate"), py::arg("no_refit"),
           py::arg("method"))
      .def("push", &PyStreamingFiller::push, py::arg("frame"))
      .def("flush", &PyStreamingFiller::flush)
      .def_property_readonly("frames_pushed", &PyStreamingFiller::frames_pushed)
      .def_property_readonly("rank", &PyStreamingFiller::rank)
      .def_property_readonly("refits", &PyStreamingFiller::refits)
      .def_property_readonly("lag", &PyStreamingFiller::lag)
      .def_property_readonly("warmup", &PyStreamingFiller::warmup);

  m.def("evaluate", &evaluate, py::arg("trials"), py::arg("gaps"), py::arg("markers"),
        py::arg("repeats"), py::arg("seed"), py::arg("methods"), py::arg("gaps_per_trial"));
  m.def("evaluation_method_names", &markerfill::app::evaluation_method_names);

  m.def("encode_frame", &encode_frame, py::arg("stream"), py::arg("sequence"),
        py::arg("source_frame"), py::arg("capture_time_ns"), py::arg("metadata_version"),
        py::arg("positions_mm"), py::arg("states") = py::none());
  m.def("encode_metadata", &encode_metadata, py::arg("stream"), py::arg("metadata_version"),
        py::arg("marker_names"), py::arg("rate"), py::arg("source"));
  m.def("encode_end_of_stream", &encode_end_of_stream, py::arg("stream"), py::arg("frame_count"),
        py::arg("last_source_frame"));
  m.def("encode_status", &encode_status, py::arg("stream"), py::arg("session_id"),
        py::arg("message"), py::arg("details_json"));
}
