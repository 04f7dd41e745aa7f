#include "markerfill/formats/c3d_writer.hpp"

#include <algorithm>
#include <cfloat>
#include <cmath>
#include <exception>
#include <new>
#include <span>
#include <string>

#include "c3d_common.hpp"
#include "file_io.hpp"
#include "text_fields.hpp"

namespace markerfill::formats {

namespace {

using detail::kC3dBlockBytes;
using detail::put_f32_le;
using detail::put_u16_le;
using detail::put_u8;

constexpr std::uint8_t kIntelProcessor = 84;
constexpr std::int8_t kPointGroup = 1;
constexpr std::int8_t kAnalogGroup = 2;
constexpr std::int8_t kTrialGroup = 3;
constexpr std::size_t kMaxMarkers = 32767;        // POINT:USED is a signed 16-bit word
constexpr std::size_t kMaxStringBytes = 255;      // C3D dimensions are single bytes
constexpr std::size_t kMaxParameterData = 32000;  // keeps the 16-bit "offset to next" positive
constexpr std::uint64_t kMaxFrameNumber = 0xffffffffULL;  // TRIAL:ACTUAL_*_FIELD hold 32 bits

// Appends group and parameter records to the parameter section.
class ParameterWriter {
 public:
  explicit ParameterWriter(std::vector<std::uint8_t>& out) : out_(out) {}

  void group(std::int8_t id, std::string_view name) {
    start_entry(name, static_cast<std::int8_t>(-id));
    put_u8(out_, 0);  // description length
    finish_entry();
  }

  // Returns the byte offset of the parameter's data in `out`.
  std::size_t parameter(std::int8_t group_id, std::string_view name, detail::C3dType type,
                        const std::vector<std::uint8_t>& dimensions,
                        const std::vector<std::uint8_t>& data) {
    start_entry(name, group_id);
    put_u8(out_, static_cast<std::uint8_t>(static_cast<std::int8_t>(type)));
    put_u8(out_, static_cast<std::uint8_t>(dimensions.size()));
    out_.insert(out_.end(), dimensions.begin(), dimensions.end());
    const std::size_t data_offset = out_.size();
    out_.insert(out_.end(), data.begin(), data.end());
    put_u8(out_, 0);  // description length
    finish_entry();
    return data_offset;
  }

  std::size_t int16(std::int8_t group_id, std::string_view name,
                    const std::vector<std::uint16_t>& values, bool as_array) {
    std::vector<std::uint8_t> data;
    for (std::uint16_t v : values) {
      put_u16_le(data, v);
    }
    const std::vector<std::uint8_t> dims =
        as_array ? std::vector<std::uint8_t>{static_cast<std::uint8_t>(values.size())}
                 : std::vector<std::uint8_t>{};
    return parameter(group_id, name, detail::C3dType::int16, dims, data);
  }

  void real(std::int8_t group_id, std::string_view name, float value) {
    std::vector<std::uint8_t> data;
    put_f32_le(data, value);
    parameter(group_id, name, detail::C3dType::real, {}, data);
  }

  void text(std::int8_t group_id, std::string_view name, std::string_view value) {
    const std::string padded = value.empty() ? std::string(" ") : std::string(value);
    const std::vector<std::uint8_t> data(padded.begin(), padded.end());
    parameter(group_id, name, detail::C3dType::character,
              {static_cast<std::uint8_t>(padded.size())}, data);
  }

  // Strings of equal width (space padded), split over NAME, NAME2, NAME3, ... so that each
  // parameter has at most 255 strings and a 16-bit offset.
  void string_array(std::int8_t group_id, std::string_view name,
                    const std::vector<std::string>& values) {
    std::size_t width = 1;
    for (const std::string& v : values) {
      width = std::max(width, v.size());
    }
    const std::size_t per_parameter = std::min<std::size_t>(255, kMaxParameterData / width);
    std::size_t index = 0;
    for (int chunk = 1; index < values.size(); ++chunk) {
      const std::size_t count = std::min(per_parameter, values.size() - index);
      std::vector<std::uint8_t> data;
      data.reserve(count * width);
      for (std::size_t i = index; i < index + count; ++i) {
        data.insert(data.end(), values[i].begin(), values[i].end());
        data.insert(data.end(), width - values[i].size(), static_cast<std::uint8_t>(' '));
      }
      const std::string chunk_name =
          chunk == 1 ? std::string(name) : std::string(name) + std::to_string(chunk);
      parameter(group_id, chunk_name, detail::C3dType::character,
                {static_cast<std::uint8_t>(width), static_cast<std::uint8_t>(count)}, data);
      index += count;
    }
  }

 private:
  void start_entry(std::string_view name, std::int8_t id) {
    put_u8(out_, static_cast<std::uint8_t>(name.size()));
    put_u8(out_, static_cast<std::uint8_t>(id));
    out_.insert(out_.end(), name.begin(), name.end());
    offset_position_ = out_.size();
    put_u16_le(out_, 0);
  }

  void finish_entry() {
    // "Offset to next" counts from the first byte of the offset field itself.
    const std::size_t offset = out_.size() - offset_position_;
    detail::set_u16_le(out_, offset_position_, static_cast<std::uint16_t>(offset));
  }

  std::vector<std::uint8_t>& out_;
  std::size_t offset_position_ = 0;
};

// Residual byte quantum for the file: the trial's own when all residuals fit in 8 bits with it.
double choose_residual_step(const Trial& trial, double max_residual) {
  const double step = trial.residual_step;
  if (std::isfinite(step) && step > 0.0 && max_residual / step < 255.5) {
    return step;
  }
  if (max_residual > 0.0) {
    return max_residual / 255.0;
  }
  const std::optional<double> mm = millimetres_per_unit(trial.units);
  return mm ? 0.1 / *mm : 0.1;
}

// What each sample becomes: invalid, modelled (valid, residual 0) or observed.
enum class Kind : std::uint8_t { invalid, modelled, observed };

Kind sample_kind(const Trial& trial, std::ptrdiff_t f, std::ptrdiff_t m) {
  if (!engine::marker_observed(trial.positions, f, m)) {
    return Kind::invalid;
  }
  if (!trial.states.empty()) {
    switch (trial.states[static_cast<std::size_t>(f * trial.marker_count() + m)]) {
      case engine::SampleState::filled:
      case engine::SampleState::coasted:
        return Kind::modelled;
      case engine::SampleState::unfillable:
      case engine::SampleState::missing:
        return Kind::invalid;
      case engine::SampleState::observed:
        break;
    }
  }
  return Kind::observed;
}

bool same_value(double a, double b) {
  return a == b || (std::isnan(a) && std::isnan(b));
}

// True when `trial` still has the shape of the C3D it was read from (markers may have been
// appended), so that it can be written over a copy of that file.
bool fits_source(const Trial& trial, const detail::C3dParsed& source) {
  const Trial& old = source.trial;
  return trial.labels.size() >= old.labels.size() && trial.labels.size() <= kMaxMarkers &&
         std::equal(old.labels.begin(), old.labels.end(), trial.labels.begin()) &&
         trial.frame_count() == old.frame_count() && trial.first_frame == old.first_frame &&
         (old.units.empty() || trial.units == old.units) &&
         source.layout.point_count == old.labels.size();
}

// A carried-through file grown by the markers of `trial` beyond the file's: the parameter
// section with POINT:LABELS / DESCRIPTIONS (and their continuations) rebuilt for every marker
// and POINT:USED / DATA_START updated, header words 2 and 9 updated, and in every frame the new
// points (invalid until written) between the file's points and its analog data. Everything
// else is copied.
struct Widened {
  std::vector<std::uint8_t> bytes;
  std::size_t data_offset = 0;
  std::size_t frame_bytes = 0;
};

bool is_point_string_parameter(std::string_view name) {
  for (std::string_view base : {std::string_view("LABELS"), std::string_view("DESCRIPTIONS")}) {
    if (name.size() >= base.size() && detail::iequals(name.substr(0, base.size()), base) &&
        std::all_of(name.begin() + static_cast<std::ptrdiff_t>(base.size()), name.end(),
                    [](char c) { return c >= '0' && c <= '9'; })) {
      return true;
    }
  }
  return false;
}

Result<Widened> widen(const Trial& trial, const detail::C3dLayout& layout, std::string_view name) {
  const std::vector<std::uint8_t>& input = *trial.c3d_source;
  const detail::C3dDecoder decoder(input, layout.processor);
  const detail::C3dEncoder encoder(layout.processor);
  const std::size_t word = layout.float_storage ? 4 : 2;
  const std::size_t section_start = (static_cast<std::size_t>(input[0]) - 1) * kC3dBlockBytes;
  const std::size_t section_end = layout.data_offset;
  auto cannot = [&](const std::string& why) {
    return io_error(name, "cannot add markers to the C3D: " + why);
  };
  if (section_end < section_start + 4) {
    return cannot("no room for the parameter section");
  }

  // The entries of the parameter section as byte ranges.
  struct Entry {
    std::size_t begin;
    std::size_t end;
    int id;
    std::string name;
  };
  std::vector<Entry> entries;
  int point_group = 0;
  for (std::size_t pos = section_start + 4; pos + 4 <= section_end;) {
    const std::size_t length =
        static_cast<std::size_t>(std::abs(static_cast<int>(decoder.i8(pos))));
    if (length == 0 || pos + 4 + length > section_end) {
      break;
    }
    const int id = decoder.i8(pos + 1);
    std::string entry_name(reinterpret_cast<const char*>(input.data() + pos + 2), length);
    const std::size_t offset_pos = pos + 2 + length;
    const std::int16_t offset = decoder.i16(offset_pos);
    const bool last = offset <= 0 || offset_pos + static_cast<std::size_t>(offset) >= section_end;
    const std::size_t end = last ? section_end : offset_pos + static_cast<std::size_t>(offset);
    if (id < 0 && detail::iequals(entry_name, "POINT")) {
      point_group = -id;
    }
    entries.push_back(Entry{pos, end, id, std::move(entry_name)});
    if (last) {
      break;
    }
    pos = end;
  }
  if (point_group == 0) {
    return cannot("it has no POINT group");
  }

  // New POINT:LABELS and DESCRIPTIONS, split in the writer's chunks, in the file's encoding.
  std::vector<std::uint8_t> strings;
  auto string_array = [&](std::string_view base, const std::vector<std::string>& values) {
    std::size_t width = 1;
    for (const std::string& v : values) {
      width = std::max(width, v.size());
    }
    const std::size_t per_parameter = std::min<std::size_t>(255, kMaxParameterData / width);
    for (std::size_t index = 0, chunk = 1; index < values.size(); ++chunk) {
      const std::size_t count = std::min(per_parameter, values.size() - index);
      const std::string chunk_name =
          chunk == 1 ? std::string(base) : std::string(base) + std::to_string(chunk);
      put_u8(strings, static_cast<std::uint8_t>(chunk_name.size()));
      put_u8(strings, static_cast<std::uint8_t>(point_group));
      strings.insert(strings.end(), chunk_name.begin(), chunk_name.end());
      const std::size_t offset_pos = strings.size();
      strings.resize(strings.size() + 2);
      put_u8(strings,
             static_cast<std::uint8_t>(static_cast<std::int8_t>(detail::C3dType::character)));
      put_u8(strings, 2);
      put_u8(strings, static_cast<std::uint8_t>(width));
      put_u8(strings, static_cast<std::uint8_t>(count));
      for (std::size_t i = index; i < index + count; ++i) {
        strings.insert(strings.end(), values[i].begin(), values[i].end());
        strings.insert(strings.end(), width - values[i].size(), static_cast<std::uint8_t>(' '));
      }
      put_u8(strings, 0);  // description length
      encoder.u16(strings, offset_pos, static_cast<std::uint16_t>(strings.size() - offset_pos));
      index += count;
    }
  };
  for (const std::string& label : trial.labels) {
    if (label.size() > kMaxStringBytes) {
      return cannot("label '" + label.substr(0, 40) + "...' is longer than 255 bytes");
    }
  }
  std::vector<std::string> descriptions = trial.descriptions;
  descriptions.resize(trial.labels.size());
  for (const std::string& description : descriptions) {
    if (description.size() > kMaxStringBytes) {
      return cannot("a description is longer than 255 bytes");
    }
  }
  string_array("LABELS", trial.labels);
  string_array("DESCRIPTIONS", descriptions);

  // Header blocks, then the section: entries copied, the string parameters replaced.
  Widened out;
  std::vector<std::uint8_t>& bytes = out.bytes;
  bytes.assign(input.begin(), input.begin() + static_cast<std::ptrdiff_t>(section_start + 4));
  bool inserted = false;
  for (const Entry& entry : entries) {
    if (entry.id == point_group && is_point_string_parameter(entry.name)) {
      if (!inserted) {
        bytes.insert(bytes.end(), strings.begin(), strings.end());
        inserted = true;
      }
      continue;
    }
    bytes.insert(bytes.end(), input.begin() + static_cast<std::ptrdiff_t>(entry.begin),
                 input.begin() + static_cast<std::ptrdiff_t>(entry.end));
  }
  if (!inserted) {
    // Nothing to extend in place (the reader names unlabelled points M<n> anyway).
    return cannot("it has no POINT:LABELS to extend");
  }
  // A zero name length ends the chain (the last entry's offset may point here).
  put_u8(bytes, 0);
  put_u8(bytes, 0);
  const std::size_t blocks = (bytes.size() - section_start + kC3dBlockBytes - 1) / kC3dBlockBytes;
  if (blocks > 255) {
    return cannot("the parameter section would exceed 255 blocks");
  }
  bytes.resize(section_start + blocks * kC3dBlockBytes, 0);
  bytes[section_start + 2] = static_cast<std::uint8_t>(blocks);
  out.data_offset = section_start + blocks * kC3dBlockBytes;
  const std::size_t data_start_block = out.data_offset / kC3dBlockBytes + 1;
  if (data_start_block > 0xffff) {
    return cannot("data start block beyond 65535");
  }

  // POINT:USED and POINT:DATA_START in the new section; header words 2 and 9.
  {
    const detail::C3dDecoder section(bytes, layout.processor);
    Result<detail::C3dParameters> parsed =
        detail::C3dParameters::parse(section, section_start, name);
    if (!parsed) {
      return cannot(parsed.error().message);
    }
    for (const char* parameter_name : {"USED", "DATA_START"}) {
      const detail::C3dParameter* p = parsed.value().find("POINT", parameter_name);
      if (p == nullptr) {
        continue;
      }
      if (p->type != detail::C3dType::int16 || p->element_count < 1) {
        return cannot(std::string("POINT:") + parameter_name + " is not a 16-bit integer");
      }
      const std::size_t value =
          parameter_name == std::string_view("USED") ? trial.labels.size() : data_start_block;
      encoder.u16(bytes, p->data_offset, static_cast<std::uint16_t>(value));
    }
  }
  encoder.u16(bytes, 2, static_cast<std::uint16_t>(trial.labels.size()));
  encoder.u16(bytes, 16, static_cast<std::uint16_t>(data_start_block));

  // Frames: the file's points, the new (invalid) points, the analog data.
  const std::size_t old_points = layout.point_count * 4 * word;
  const std::size_t new_points = (trial.labels.size() - layout.point_count) * 4 * word;
  out.frame_bytes = layout.frame_bytes + new_points;
  std::vector<std::uint8_t> invalid(new_points, 0);
  for (std::size_t at = 0; at < new_points; at += 4 * word) {
    if (layout.float_storage) {
      encoder.f32(invalid, at + 12, -1.0F);
    } else {
      encoder.i16(invalid, at + 6, -1);
    }
  }
  bytes.reserve(
      out.data_offset + layout.frame_count * out.frame_bytes +
      (input.size() -
       std::min(input.size(), layout.data_offset + layout.frame_count * layout.frame_bytes)));
  for (std::size_t f = 0; f < layout.frame_count; ++f) {
    const auto frame =
        input.begin() + static_cast<std::ptrdiff_t>(layout.data_offset + f * layout.frame_bytes);
    bytes.insert(bytes.end(), frame, frame + static_cast<std::ptrdiff_t>(old_points));
    bytes.insert(bytes.end(), invalid.begin(), invalid.end());
    bytes.insert(bytes.end(), frame + static_cast<std::ptrdiff_t>(old_points),
                 frame + static_cast<std::ptrdiff_t>(layout.frame_bytes));
  }
  const std::size_t data_end = layout.data_offset + layout.frame_count * layout.frame_bytes;
  if (data_end < input.size()) {
    bytes.insert(bytes.end(), input.begin() + static_cast<std::ptrdiff_t>(data_end), input.end());
  }
  bytes.resize((bytes.size() + kC3dBlockBytes - 1) / kC3dBlockBytes * kC3dBlockBytes, 0);
  return out;
}

// The source file with the point samples that differ from it rewritten in its own storage
// (processor, int16 / float, POINT:SCALE); everything else stays byte for byte.
Result<std::vector<std::uint8_t>> encode_carried(const Trial& trial,
                                                 const detail::C3dParsed& source,
                                                 std::string_view name) {
  const detail::C3dLayout& layout = source.layout;
  const Trial& old = source.trial;
  const std::vector<std::uint8_t>& input = *trial.c3d_source;
  const detail::C3dDecoder decoder(input, layout.processor);
  const detail::C3dEncoder encoder(layout.processor);
  const std::size_t word = layout.float_storage ? 4 : 2;
  std::vector<std::uint8_t> out;
  std::size_t data_offset = layout.data_offset;
  std::size_t frame_bytes = layout.frame_bytes;
  if (trial.labels.size() == layout.point_count) {
    out = input;
  } else {
    Result<Widened> widened = widen(trial, layout, name);
    if (!widened) {
      return widened.error();
    }
    out = std::move(widened.value().bytes);
    data_offset = widened.value().data_offset;
    frame_bytes = widened.value().frame_bytes;
  }
  const double abs_scale = std::abs(layout.scale);
  const bool have_residuals = trial.residuals.size() != 0;

  // XYZ of sample (f, m) in the file's encoding, into `xyz`; false when it does not fit.
  std::uint8_t xyz[12] = {};
  auto encode_xyz = [&](std::ptrdiff_t f, std::ptrdiff_t m) {
    for (std::size_t axis = 0; axis < 3; ++axis) {
      const double v = trial.positions(f, 3 * m + static_cast<std::ptrdiff_t>(axis));
      if (layout.float_storage) {
        if (!(std::abs(v) <= FLT_MAX)) {
          return false;
        }
        encoder.f32(xyz, 4 * axis, static_cast<float>(v));
      } else {
        const double stored = std::round(v / layout.scale);
        if (!(stored >= -32768.0 && stored <= 32767.0)) {
          return false;
        }
        encoder.i16(xyz, 2 * axis, static_cast<std::int16_t>(stored));
      }
    }
    return true;
  };
  // The 4th word: camera mask (high byte) and residual byte, or -1 for an invalid point.
  auto put_word4 = [&](std::size_t offset, int mask, int residual_byte) {
    if (layout.float_storage) {
      const float value =
          residual_byte < 0 ? -1.0F : static_cast<float>(mask * 256 + residual_byte);
      encoder.f32(out, offset + 12, value);
    } else {
      const int value = residual_byte < 0 ? -1 : ((mask & 0x7f) << 8) | residual_byte;
      encoder.i16(out, offset + 6, static_cast<std::int16_t>(value));
    }
  };
  auto source_mask = [&](std::size_t offset) {
    if (layout.float_storage) {
      const double w = decoder.f32(offset + 12);
      return w >= 0.0 ? static_cast<int>(static_cast<std::uint32_t>(std::min(w, 65535.0)) >> 8) : 0;
    }
    return (decoder.i16(offset + 6) >> 8) & 0x7f;
  };
  auto residual_byte_of = [&](std::ptrdiff_t f, std::ptrdiff_t m) {
    const double r = have_residuals ? trial.residuals(f, m) : -1.0;
    if (!(std::isfinite(r) && r >= 0.0)) {
      return 1;  // unknown: one step, a valid observed point
    }
    return static_cast<int>(std::clamp(std::lround(r / abs_scale), r > 0.0 ? 1L : 0L, 255L));
  };

  const std::ptrdiff_t frames = trial.frame_count();
  const std::ptrdiff_t markers = trial.marker_count();
  const auto old_markers = static_cast<std::ptrdiff_t>(layout.point_count);
  for (std::ptrdiff_t f = 0; f < frames; ++f) {
    for (std::ptrdiff_t m = 0; m < markers; ++m) {
      const std::size_t in_offset = layout.data_offset +
                                    static_cast<std::size_t>(f) * layout.frame_bytes +
                                    static_cast<std::size_t>(m) * 4 * word;
      const std::size_t offset = data_offset + static_cast<std::size_t>(f) * frame_bytes +
                                 static_cast<std::size_t>(m) * 4 * word;
      const Kind kind = sample_kind(trial, f, m);
      const bool was_valid = m < old_markers && engine::marker_observed(old.positions, f, m);
      if (kind == Kind::invalid) {
        if (was_valid) {
          std::fill_n(xyz, sizeof xyz, std::uint8_t{0});
          std::copy_n(xyz, 3 * word, out.begin() + static_cast<std::ptrdiff_t>(offset));
          put_word4(offset, 0, -1);
        }
        continue;
      }
      bool same_xyz = was_valid;
      for (std::ptrdiff_t axis = 0; axis < 3 && same_xyz; ++axis) {
        same_xyz = trial.positions(f, 3 * m + axis) == old.positions(f, 3 * m + axis);
      }
      if (!same_xyz || !was_valid) {
        if (!encode_xyz(f, m)) {
          return io_error(name, "cannot write C3D: a coordinate of marker '" +
                                    trial.labels[static_cast<std::size_t>(m)] + "' at frame " +
                                    std::to_string(trial.first_frame + f) +
                                    " does not fit the file's storage (POINT:SCALE " +
                                    std::to_string(layout.scale) + ")");
        }
        same_xyz = was_valid && std::equal(xyz, xyz + 3 * word,
                                           input.begin() + static_cast<std::ptrdiff_t>(in_offset));
      }
      if (kind == Kind::observed && was_valid) {
        if (!same_xyz) {
          std::copy_n(xyz, 3 * word, out.begin() + static_cast<std::ptrdiff_t>(offset));
        }
        if (have_residuals && !same_value(trial.residuals(f, m), old.residuals(f, m))) {
          put_word4(offset, source_mask(in_offset), residual_byte_of(f, m));
        }
        continue;
      }
      // A filled (modelled) sample, or an observed one where the file has none: new point,
      // no camera saw it (mask 0).
      std::copy_n(xyz, 3 * word, out.begin() + static_cast<std::ptrdiff_t>(offset));
      put_word4(offset, 0, kind == Kind::modelled ? 0 : residual_byte_of(f, m));
    }
  }
  return out;
}

// What a minimal C3D of `trial`'s layout (labels, rate, units) cannot hold, whatever its frames.
Result<void> check_minimal_layout(const Trial& trial, std::string_view name) {
  const std::size_t markers = trial.labels.size();
  if (markers > kMaxMarkers) {
    return io_error(name, "cannot write C3D: " + std::to_string(markers) +
                              " markers, the format allows at most 32767");
  }
  if (trial.first_frame < 1) {
    return io_error(name,
                    "cannot write C3D: frame numbers start at 1 in C3D, the trial starts at " +
                        std::to_string(trial.first_frame));
  }
  if (!std::isfinite(trial.rate_hz) || trial.rate_hz < 0.0 || trial.rate_hz > FLT_MAX) {
    return io_error(name, "cannot write C3D: invalid rate");
  }
  // Readers divide by POINT:RATE; a file without one cannot be used as a C3D.
  if (trial.rate_hz == 0.0) {
    return io_error(name, "cannot write C3D: the frame rate is unknown (POINT:RATE must be > 0)");
  }
  for (const std::string& label : trial.labels) {
    if (label.size() > kMaxStringBytes) {
      return io_error(name, "cannot write C3D: label '" + label.substr(0, 40) +
                                "...' is longer than 255 bytes");
    }
  }
  for (const std::string& description : trial.descriptions) {
    if (description.size() > kMaxStringBytes) {
      return io_error(name, "cannot write C3D: a description is longer than 255 bytes");
    }
  }
  if (trial.units.size() > kMaxStringBytes) {
    return io_error(name, "cannot write C3D: unit name longer than 255 bytes");
  }
  return {};
}

}  // namespace

namespace detail {

Result<std::vector<std::uint8_t>> encode_c3d_preamble(const Trial& layout, std::uint64_t frames,
                                                      double residual_step,
                                                      bool room_for_any_frame_count,
                                                      std::string_view name) {
  if (const Result<void> checked = check_minimal_layout(layout, name); !checked) {
    return checked.error();
  }
  const std::size_t markers = layout.labels.size();
  const auto first = static_cast<std::uint64_t>(layout.first_frame);
  if (first + frames - (frames > 0 ? 1 : 0) > kMaxFrameNumber) {
    return io_error(name, "cannot write C3D: frame numbers beyond 2^32 - 1");
  }
  const std::uint64_t last = first + frames - 1;  // first - 1 for an empty trial
  const double step = residual_step;

  // Parameter section, starting in block 2.
  std::vector<std::uint8_t> section;
  put_u8(section, 1);
  put_u8(section, detail::kC3dHeaderKey);
  put_u8(section, 0);  // number of parameter blocks, patched below
  put_u8(section, kIntelProcessor);
  ParameterWriter writer(section);
  writer.group(kPointGroup, "POINT");
  writer.int16(kPointGroup, "USED", {static_cast<std::uint16_t>(markers)}, false);
  writer.real(kPointGroup, "SCALE", static_cast<float>(-step));
  writer.real(kPointGroup, "RATE", static_cast<float>(layout.rate_hz));
  const bool short_count = frames <= 32767;
  if (short_count) {
    writer.int16(kPointGroup, "FRAMES", {static_cast<std::uint16_t>(frames)}, false);
  } else {
    writer.real(kPointGroup, "FRAMES", static_cast<float>(frames));
  }
  const std::size_t data_start_offset = writer.int16(kPointGroup, "DATA_START", {0}, false);
  writer.text(kPointGroup, "UNITS", layout.units);
  if (markers > 0) {
    writer.string_array(kPointGroup, "LABELS", layout.labels);
    std::vector<std::string> descriptions = layout.descriptions;
    descriptions.resize(markers);
    writer.string_array(kPointGroup, "DESCRIPTIONS", descriptions);
  }
  writer.group(kAnalogGroup, "ANALOG");
  writer.int16(kAnalogGroup, "USED", {0}, false);
  writer.real(kAnalogGroup, "RATE", static_cast<float>(layout.rate_hz));
  writer.group(kTrialGroup, "TRIAL");
  const std::uint64_t end_field = last;  // before the start field for an empty trial
  writer.int16(
      kTrialGroup, "ACTUAL_START_FIELD",
      {static_cast<std::uint16_t>(first & 0xffffU), static_cast<std::uint16_t>(first >> 16)}, true);
  writer.int16(kTrialGroup, "ACTUAL_END_FIELD",
               {static_cast<std::uint16_t>(end_field & 0xffffU),
                static_cast<std::uint16_t>(end_field >> 16)},
               true);
  // The last entry's offset points at a zero name length, which ends the chain.
  put_u8(section, 0);
  put_u8(section, 0);
  // A real POINT:FRAMES takes 2 bytes more than an int16 one: a section sized for it keeps
  // its length whatever the final count.
  const std::size_t sized_for =
      section.size() + (room_for_any_frame_count && short_count ? std::size_t{2} : 0);
  const std::size_t parameter_blocks = (sized_for + kC3dBlockBytes - 1) / kC3dBlockBytes;
  if (parameter_blocks > 255) {
    return io_error(name, "cannot write C3D: parameter section too large");
  }
  section.resize(parameter_blocks * kC3dBlockBytes, 0);
  section[2] = static_cast<std::uint8_t>(parameter_blocks);
  const std::size_t data_start_block = 2 + parameter_blocks;
  detail::set_u16_le(section, data_start_offset, static_cast<std::uint16_t>(data_start_block));

  std::vector<std::uint8_t> out;
  out.reserve(kC3dBlockBytes + section.size());
  // Header block (word numbers as in the C3D manual).
  out.resize(kC3dBlockBytes, 0);
  out[0] = 2;  // parameter section starts in block 2
  out[1] = detail::kC3dHeaderKey;
  detail::set_u16_le(out, 2, static_cast<std::uint16_t>(markers));  // word 2
  detail::set_u16_le(out, 4, 0);                                    // word 3: analog words
  detail::set_u16_le(out, 6, static_cast<std::uint16_t>(std::min<std::uint64_t>(first, 0xffff)));
  detail::set_u16_le(out, 8, static_cast<std::uint16_t>(std::min<std::uint64_t>(last, 0xffff)));
  detail::set_u16_le(out, 10, 0);                          // word 6: maximum interpolation gap
  detail::set_f32_le(out, 12, static_cast<float>(-step));  // words 7-8
  detail::set_u16_le(out, 16, static_cast<std::uint16_t>(data_start_block));  // word 9
  detail::set_u16_le(out, 18, 0);  // word 10: analog samples per frame
  detail::set_f32_le(out, 20, static_cast<float>(layout.rate_hz));  // words 11-12
  out.insert(out.end(), section.begin(), section.end());
  return out;
}

double c3d_residual_step(const Trial& trial, double max_residual) {
  return choose_residual_step(trial, max_residual);
}

Result<void> append_c3d_points(const Trial& rows, double residual_step,
                               std::vector<std::uint8_t>& out, std::string_view name) {
  const std::ptrdiff_t frames = rows.positions.rows();
  const std::ptrdiff_t columns = rows.marker_count();
  const double step = residual_step;
  auto known_residual = [&](std::ptrdiff_t f, std::ptrdiff_t m) {
    if (rows.residuals.size() == 0) {
      return -1.0;
    }
    const double r = rows.residuals(f, m);
    return std::isfinite(r) && r >= 0.0 ? r : -1.0;
  };
  for (std::ptrdiff_t f = 0; f < frames; ++f) {
    for (std::ptrdiff_t m = 0; m < columns; ++m) {
      for (int axis = 0; axis < 3; ++axis) {
        const double v = rows.positions(f, 3 * m + axis);
        if (std::isfinite(v) && std::abs(v) > FLT_MAX) {
          return io_error(name, "cannot write C3D: coordinate out of 32-bit float range");
        }
      }
    }
  }
  out.reserve(out.size() + static_cast<std::size_t>(frames * columns) * 16);
  for (std::ptrdiff_t f = 0; f < frames; ++f) {
    for (std::ptrdiff_t m = 0; m < columns; ++m) {
      const Kind kind = sample_kind(rows, f, m);
      if (kind == Kind::invalid) {
        put_f32_le(out, 0.0F);
        put_f32_le(out, 0.0F);
        put_f32_le(out, 0.0F);
        put_f32_le(out, -1.0F);
        continue;
      }
      for (int axis = 0; axis < 3; ++axis) {
        put_f32_le(out, static_cast<float>(rows.positions(f, 3 * m + axis)));
      }
      long residual_word = 0;
      if (kind == Kind::observed) {
        const double r = known_residual(f, m);
        residual_word = r < 0.0 ? 1 : std::clamp(std::lround(r / step), r > 0.0 ? 1L : 0L, 255L);
      }
      put_f32_le(out, static_cast<float>(residual_word));
    }
  }
  return {};
}

}  // namespace detail

namespace {

Result<std::vector<std::uint8_t>> encode_c3d_unchecked(const Trial& trial, std::string_view name) {
  if (const Expected<void, Error> shape = check_shape(trial); !shape) {
    return io_error(name, "cannot write C3D: " + shape.error().message);
  }
  if (const Result<void> checked = check_minimal_layout(trial, name); !checked) {
    return checked.error();
  }
  const auto frames = static_cast<std::uint64_t>(trial.positions.rows());
  const auto rows = static_cast<std::ptrdiff_t>(frames);
  const std::ptrdiff_t columns = trial.marker_count();
  double max_residual = 0.0;
  if (trial.residuals.size() != 0) {
    for (std::ptrdiff_t f = 0; f < rows; ++f) {
      for (std::ptrdiff_t m = 0; m < columns; ++m) {
        const double r = trial.residuals(f, m);
        if (std::isfinite(r) && r >= 0.0 && sample_kind(trial, f, m) == Kind::observed) {
          max_residual = std::max(max_residual, r);
        }
      }
    }
  }
  const double step = choose_residual_step(trial, max_residual);
  if (!(step < 1e30)) {
    return io_error(name, "cannot write C3D: residuals out of range");
  }
  Result<std::vector<std::uint8_t>> preamble =
      detail::encode_c3d_preamble(trial, frames, step, false, name);
  if (!preamble) {
    return preamble.error();
  }
  std::vector<std::uint8_t> out = std::move(preamble.value());
  if (Result<void> points = detail::append_c3d_points(trial, step, out, name); !points) {
    return points.error();
  }
  out.resize((out.size() + kC3dBlockBytes - 1) / kC3dBlockBytes * kC3dBlockBytes, 0);
  return out;
}

}  // namespace

Result<std::vector<std::uint8_t>> encode_c3d(const Trial& trial, std::string_view source_name) {
  try {
    if (trial.c3d_source && check_shape(trial)) {
      Result<detail::C3dParsed> source = detail::parse_c3d_layout(*trial.c3d_source, source_name);
      if (source && fits_source(trial, source.value())) {
        return encode_carried(trial, source.value(), source_name);
      }
    }
    return encode_c3d_unchecked(trial, source_name);
  } catch (const std::bad_alloc&) {
    return io_error(source_name, "out of memory while encoding C3D");
  } catch (const std::exception& e) {
    return io_error(source_name, std::string("unexpected error: ") + e.what());
  }
}

Result<void> write_c3d(const std::filesystem::path& path, const Trial& trial) {
  Result<std::vector<std::uint8_t>> bytes = encode_c3d(trial, path.string());
  if (!bytes) {
    return bytes.error();
  }
  const std::vector<std::uint8_t>& data = bytes.value();
  return detail::write_file(
      path, std::string_view(reinterpret_cast<const char*>(data.data()), data.size()));
}

}  // namespace markerfill::formats
