#include "markerfill/formats/c3d_reader.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <exception>
#include <limits>
#include <new>
#include <optional>
#include <string>

#include "c3d_common.hpp"
#include "file_io.hpp"
#include "text_fields.hpp"

namespace markerfill::formats {

namespace {

using detail::C3dDecoder;
using detail::C3dParameter;
using detail::C3dParameters;
using detail::C3dProcessor;
using detail::kC3dBlockBytes;

// Frame counts above this are treated as corrupt (C3D frame numbers are at most 32 bits and
// the data must fit in the file anyway).
constexpr double kMaxFrameCount = 2147483647.0;

std::string format_number(double value) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%g", value);
  return buffer;
}

std::optional<std::size_t> count_from(std::optional<double> value) {
  if (!value || !std::isfinite(*value) || *value < 0.0 || *value > kMaxFrameCount ||
      std::floor(*value) != *value) {
    return std::nullopt;
  }
  return static_cast<std::size_t>(*value);
}

// A 32-bit frame number from a TRIAL:ACTUAL_*_FIELD parameter (two unsigned 16-bit words,
// low word first).
std::optional<std::uint64_t> trial_field(const C3dParameters& parameters, std::string_view name) {
  const C3dParameter* parameter = parameters.find("TRIAL", name);
  if (parameter == nullptr || parameter->type != detail::C3dType::int16 ||
      parameter->element_count < 2) {
    return std::nullopt;
  }
  const std::optional<double> low = parameters.unsigned_number(*parameter, 0);
  const std::optional<double> high = parameters.unsigned_number(*parameter, 1);
  if (!low || !high) {
    return std::nullopt;
  }
  return static_cast<std::uint64_t>(*low) + 65536U * static_cast<std::uint64_t>(*high);
}

// Concatenation of POINT:<base>, POINT:<base>2, POINT:<base>3, ... (strings continued in the
// numbered parameters once the first is full).
std::vector<std::string> continued_strings(const C3dParameters& parameters, std::string_view base,
                                           std::size_t wanted, bool& found) {
  std::vector<std::string> out;
  found = false;
  for (int k = 1; out.size() < wanted; ++k) {
    const std::string name = k == 1 ? std::string(base) : std::string(base) + std::to_string(k);
    const C3dParameter* parameter = parameters.find("POINT", name);
    if (parameter == nullptr) {
      break;
    }
    found = true;
    for (std::string& text : parameters.strings(*parameter)) {
      out.push_back(std::move(text));
    }
  }
  if (out.size() > wanted) {
    out.resize(wanted);
  }
  return out;
}

Result<Trial> parse_c3d_unchecked(std::span<const std::uint8_t> bytes, std::string_view name,
                                  const ReadOptions& options, detail::C3dLayout& layout) {
  const std::size_t size = bytes.size();
  if (size == 0) {
    return io_error(name, "empty file");
  }
  if (size < kC3dBlockBytes) {
    return io_error(name, "too small for a C3D header (" + std::to_string(size) +
                              " bytes, a header block is 512)");
  }
  if (bytes[1] != detail::kC3dHeaderKey) {
    char problem[96];
    std::snprintf(problem, sizeof problem,
                  "not a C3D file (header byte 2 is 0x%02x, expected 0x50)", bytes[1]);
    return io_error(name, problem);
  }
  const std::size_t parameter_block = bytes[0];
  if (parameter_block == 0) {
    return io_error(name, "corrupt header: parameter section in block 0");
  }
  const std::size_t section_start = (parameter_block - 1) * kC3dBlockBytes;
  if (section_start + 4 > size) {
    return io_error(name, "truncated parameter section at byte " + std::to_string(section_start));
  }
  const std::uint8_t processor_code = bytes[section_start + 3];
  if (processor_code < 84 || processor_code > 86) {
    return io_error(name, "unsupported processor type " + std::to_string(processor_code) +
                              " (expected 84 Intel, 85 DEC or 86 MIPS)");
  }
  const auto processor = static_cast<C3dProcessor>(processor_code);
  const C3dDecoder decoder(bytes, processor);

  // Header words are numbered from 1 as in the C3D manual.
  auto word = [&](std::size_t number) { return decoder.u16(2 * (number - 1)); };
  const std::size_t point_count = word(2);
  const std::size_t analog_words_per_frame = word(3);
  const std::size_t header_first = word(4);
  const std::size_t header_last = word(5);
  const double header_scale = decoder.f32(12);
  const std::size_t header_data_start = word(9);
  const double header_rate = decoder.f32(20);

  Result<C3dParameters> parsed = C3dParameters::parse(decoder, section_start, name);
  if (!parsed) {
    return parsed.error();
  }
  const C3dParameters& parameters = parsed.value();
  auto number = [&](std::string_view group, std::string_view parameter_name) {
    const C3dParameter* parameter = parameters.find(group, parameter_name);
    return parameter != nullptr ? parameters.number(*parameter) : std::nullopt;
  };
  auto unsigned_number = [&](std::string_view group, std::string_view parameter_name) {
    const C3dParameter* parameter = parameters.find(group, parameter_name);
    return parameter != nullptr ? parameters.unsigned_number(*parameter) : std::nullopt;
  };

  const double scale = number("POINT", "SCALE").value_or(header_scale);
  if (!std::isfinite(scale) || scale == 0.0) {
    return io_error(name, "invalid POINT:SCALE " + format_number(scale));
  }
  const bool float_storage = scale < 0.0;
  const double abs_scale = std::abs(scale);

  double rate_hz = number("POINT", "RATE").value_or(header_rate);
  if (!std::isfinite(rate_hz) || rate_hz < 0.0) {
    return io_error(name, "invalid POINT:RATE " + format_number(rate_hz));
  }
  if (rate_hz == 0.0 && std::isfinite(header_rate) && header_rate > 0.0) {
    rate_hz = header_rate;
  }
  if (rate_hz == 0.0) {
    rate_hz = options.fallback_rate_hz;
  }

  std::size_t data_start_block = header_data_start;
  if (const std::optional<std::size_t> block = count_from(unsigned_number("POINT", "DATA_START"));
      block && *block > 0) {
    data_start_block = *block;
  }
  if (data_start_block < 2) {
    return io_error(name, "invalid data start block " + std::to_string(data_start_block));
  }
  const std::size_t data_offset = (data_start_block - 1) * kC3dBlockBytes;
  if (data_offset > size) {
    return io_error(name, "truncated file: the data section starts at byte " +
                              std::to_string(data_offset) + " but the file has " +
                              std::to_string(size) + " bytes");
  }
  const std::size_t available = size - data_offset;
  const std::size_t word_bytes = float_storage ? 4 : 2;
  const std::size_t frame_bytes = (4 * point_count + analog_words_per_frame) * word_bytes;

  // Frame count; see the header comment for the order of preference. kUnknown marks a
  // candidate the file does not provide.
  constexpr std::size_t kUnknown = static_cast<std::size_t>(-1);
  const std::size_t header_count =
      header_last >= header_first ? header_last - header_first + 1 : kUnknown;
  const std::size_t parameter_count =
      count_from(unsigned_number("POINT", "FRAMES")).value_or(kUnknown);
  std::size_t trial_count = kUnknown;
  const std::optional<std::uint64_t> trial_start = trial_field(parameters, "ACTUAL_START_FIELD");
  const std::optional<std::uint64_t> trial_end = trial_field(parameters, "ACTUAL_END_FIELD");
  const std::uint64_t trial_start_frame = trial_start.value_or(0);
  if (trial_start && trial_end && *trial_end >= *trial_start) {
    trial_count = count_from(static_cast<double>(*trial_end - *trial_start + 1)).value_or(kUnknown);
  }
  auto fits = [&](std::size_t frames) {
    return frames != kUnknown && (frame_bytes == 0 || frames <= available / frame_bytes);
  };
  std::size_t frame_count = 0;
  auto first_frame = static_cast<std::int64_t>(header_first);
  if (frame_bytes == 0) {
    frame_count = header_count != kUnknown ? header_count : 0;
  } else if ((parameter_count == kUnknown || parameter_count == header_count) &&
             fits(header_count)) {
    frame_count = header_count;
  } else if (fits(trial_count) && (parameter_count == kUnknown || parameter_count == trial_count ||
                                   parameter_count == (trial_count & 0xffffU))) {
    frame_count = trial_count;
    first_frame = static_cast<std::int64_t>(trial_start_frame);
  } else if (fits(parameter_count)) {
    frame_count = parameter_count;
  } else if (fits(header_count)) {
    frame_count = header_count;
  } else if (header_count != kUnknown || parameter_count != kUnknown) {
    const std::size_t wanted = header_count != kUnknown ? header_count : parameter_count;
    std::string problem = "truncated data section: ";
    problem += std::to_string(wanted);
    problem += " frames of ";
    problem += std::to_string(frame_bytes);
    problem += " bytes need ";
    problem += std::to_string(wanted * frame_bytes);
    problem += " bytes from byte ";
    problem += std::to_string(data_offset);
    problem += ", the file has ";
    problem += std::to_string(available);
    return io_error(name, problem);
  }

  // The header holds 16-bit frame numbers; a writer that needed more saturates them and puts
  // the real first frame in TRIAL:ACTUAL_START_FIELD.
  if (trial_count == frame_count && trial_start_frame > 0xffffU && header_first == 0xffffU) {
    first_frame = static_cast<std::int64_t>(trial_start_frame);
  }

  Trial trial;
  bool found_labels = false;
  trial.labels = continued_strings(parameters, "LABELS", point_count, found_labels);
  trial.labels.resize(point_count);
  for (std::size_t i = 0; i < point_count; ++i) {
    if (trial.labels[i].empty()) {
      trial.labels[i] = detail::default_marker_label(i);
    }
  }
  bool found_descriptions = false;
  trial.descriptions =
      continued_strings(parameters, "DESCRIPTIONS", point_count, found_descriptions);
  if (found_descriptions) {
    trial.descriptions.resize(point_count);
  } else {
    trial.descriptions.clear();
  }
  if (const C3dParameter* units = parameters.find("POINT", "UNITS"); units != nullptr) {
    const std::vector<std::string> texts = parameters.strings(*units);
    if (!texts.empty()) {
      trial.units = texts.front();
    }
  }
  if (trial.units.empty()) {
    trial.units = options.fallback_units;
  }
  trial.rate_hz = rate_hz;
  trial.first_frame = first_frame;
  trial.residual_step = abs_scale;
  trial.source_format = "C3D ";
  trial.source_format += detail::processor_name(processor);
  trial.source_format += float_storage ? " float" : " int16";
  trial.source_format += ", POINT:SCALE ";
  trial.source_format += format_number(scale);
  if (analog_words_per_frame > 0) {
    trial.source_format += ", ";
    trial.source_format += std::to_string(analog_words_per_frame);
    trial.source_format += " analog words/frame";
  }

  layout.processor = processor;
  layout.float_storage = float_storage;
  layout.scale = scale;
  layout.point_count = point_count;
  layout.analog_words_per_frame = analog_words_per_frame;
  layout.data_offset = data_offset;
  layout.frame_bytes = frame_bytes;
  layout.frame_count = frame_count;

  const auto frames = static_cast<std::ptrdiff_t>(frame_count);
  const auto points = static_cast<std::ptrdiff_t>(point_count);
  trial.positions.resize(frames, 3 * points);
  trial.residuals.resize(frames, points);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::size_t point_bytes = 4 * word_bytes;
  for (std::ptrdiff_t f = 0; f < frames && point_count > 0; ++f) {
    const std::size_t frame_offset = data_offset + static_cast<std::size_t>(f) * frame_bytes;
    for (std::ptrdiff_t p = 0; p < points; ++p) {
      const std::size_t offset = frame_offset + static_cast<std::size_t>(p) * point_bytes;
      double x = 0.0;
      double y = 0.0;
      double z = 0.0;
      bool valid = true;
      double residual = nan;
      if (float_storage) {
        x = decoder.f32(offset);
        y = decoder.f32(offset + 4);
        z = decoder.f32(offset + 8);
        const double word4 = decoder.f32(offset + 12);
        valid = !(word4 < 0.0);
        if (valid && std::isfinite(word4)) {
          const auto packed = static_cast<std::uint32_t>(std::min(word4, 65535.0));
          residual = static_cast<double>(packed & 0xffU) * abs_scale;
        }
      } else {
        x = decoder.i16(offset) * scale;
        y = decoder.i16(offset + 2) * scale;
        z = decoder.i16(offset + 4) * scale;
        const std::int16_t word4 = decoder.i16(offset + 6);
        valid = word4 >= 0;
        residual = static_cast<double>(word4 & 0xff) * abs_scale;
      }
      const bool missing = !valid || !std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z) ||
                           (x == 0.0 && y == 0.0 && z == 0.0);
      if (missing) {
        x = y = z = residual = nan;
      }
      trial.positions(f, 3 * p) = x;
      trial.positions(f, 3 * p + 1) = y;
      trial.positions(f, 3 * p + 2) = z;
      trial.residuals(f, p) = residual;
    }
  }
  return trial;
}

Result<Trial> parse_guarded(std::span<const std::uint8_t> bytes, std::string_view source_name,
                            const ReadOptions& options, detail::C3dLayout& layout) {
  try {
    return parse_c3d_unchecked(bytes, source_name, options, layout);
  } catch (const std::bad_alloc&) {
    return io_error(source_name, "out of memory while reading the C3D data");
  } catch (const std::exception& e) {
    return io_error(source_name, std::string("unexpected error: ") + e.what());
  } catch (...) {
    return io_error(source_name, "unexpected error");
  }
}

}  // namespace

Result<Trial> parse_c3d(std::span<const std::uint8_t> bytes, std::string_view source_name,
                        const ReadOptions& options) {
  detail::C3dLayout layout;
  Result<Trial> trial = parse_guarded(bytes, source_name, options, layout);
  if (trial) {
    trial.value().c3d_source =
        std::make_shared<const std::vector<std::uint8_t>>(bytes.begin(), bytes.end());
  }
  return trial;
}

Result<Trial> read_c3d(const std::filesystem::path& path, const ReadOptions& options) {
  Result<std::vector<std::uint8_t>> bytes = detail::read_file_bytes(path);
  if (!bytes) {
    return bytes.error();
  }
  auto source = std::make_shared<const std::vector<std::uint8_t>>(std::move(bytes).value());
  detail::C3dLayout layout;
  Result<Trial> trial = parse_guarded(*source, path.string(), options, layout);
  if (trial) {
    trial.value().c3d_source = std::move(source);
  }
  return trial;
}

namespace detail {

Result<C3dParsed> parse_c3d_layout(std::span<const std::uint8_t> bytes,
                                   std::string_view source_name) {
  C3dParsed parsed;
  Result<Trial> trial = parse_guarded(bytes, source_name, ReadOptions{}, parsed.layout);
  if (!trial) {
    return trial.error();
  }
  parsed.trial = std::move(trial).value();
  return parsed;
}

}  // namespace detail

Result<C3dContents> c3d_contents(std::span<const std::uint8_t> bytes,
                                 std::string_view source_name) {
  Result<detail::C3dParsed> parsed = detail::parse_c3d_layout(bytes, source_name);
  if (!parsed) {
    return parsed.error();
  }
  const detail::C3dLayout& layout = parsed.value().layout;
  const C3dDecoder decoder(bytes, layout.processor);
  const std::size_t section_start = (static_cast<std::size_t>(bytes[0]) - 1) * kC3dBlockBytes;
  Result<C3dParameters> read = C3dParameters::parse(decoder, section_start, source_name);
  if (!read) {
    return read.error();
  }
  const C3dParameters& parameters = read.value();
  C3dContents out;
  out.parameter_section.assign(
      bytes.begin() + static_cast<std::ptrdiff_t>(section_start),
      bytes.begin() + static_cast<std::ptrdiff_t>(std::max(section_start, layout.data_offset)));

  // Analog: ANALOG:USED channels when they divide the words per frame, else one per word.
  const std::size_t words = layout.analog_words_per_frame;
  std::size_t channels = words;
  if (const C3dParameter* used = parameters.find("ANALOG", "USED"); used != nullptr) {
    const std::size_t n = count_from(parameters.unsigned_number(*used)).value_or(0);
    if (n > 0 && words % n == 0) {
      channels = n;
    }
  }
  if (words > 0 && layout.frame_count > 0) {
    const std::size_t per_frame = words / channels;
    const std::size_t word_bytes = layout.float_storage ? 4 : 2;
    out.analog.resize(static_cast<std::ptrdiff_t>(layout.frame_count * per_frame),
                      static_cast<std::ptrdiff_t>(channels));
    for (std::size_t f = 0; f < layout.frame_count; ++f) {
      const std::size_t base =
          layout.data_offset + f * layout.frame_bytes + 4 * layout.point_count * word_bytes;
      for (std::size_t w = 0; w < words; ++w) {
        const std::size_t at = base + w * word_bytes;
        const double value = layout.float_storage ? decoder.f32(at) : decoder.i16(at);
        out.analog(static_cast<std::ptrdiff_t>(f * per_frame + w / channels),
                   static_cast<std::ptrdiff_t>(w % channels)) = value;
      }
    }
    std::vector<std::string> labels;
    for (int k = 1; labels.size() < channels; ++k) {
      const std::string name = k == 1 ? "LABELS" : "LABELS" + std::to_string(k);
      const C3dParameter* parameter = parameters.find("ANALOG", name);
      if (parameter == nullptr) {
        break;
      }
      for (std::string& text : parameters.strings(*parameter)) {
        labels.push_back(std::move(text));
      }
    }
    labels.resize(channels);
    out.analog_labels = std::move(labels);
  }
  if (const C3dParameter* rate = parameters.find("ANALOG", "RATE"); rate != nullptr) {
    out.analog_rate_hz = parameters.number(*rate).value_or(0.0);
  }

  // Events: the EVENT group, else the header's.
  const C3dParameter* used = parameters.find("EVENT", "USED");
  const C3dParameter* times = parameters.find("EVENT", "TIMES");
  const std::size_t event_count =
      used != nullptr ? count_from(parameters.unsigned_number(*used)).value_or(0) : 0;
  if (event_count > 0 && times != nullptr && times->type == detail::C3dType::real &&
      times->element_count >= 2 * event_count) {
    std::vector<std::string> labels;
    std::vector<std::string> contexts;
    if (const C3dParameter* p = parameters.find("EVENT", "LABELS"); p != nullptr) {
      labels = parameters.strings(*p);
    }
    if (const C3dParameter* p = parameters.find("EVENT", "CONTEXTS"); p != nullptr) {
      contexts = parameters.strings(*p);
    }
    labels.resize(event_count);
    contexts.resize(event_count);
    for (std::size_t i = 0; i < event_count; ++i) {
      const double minutes = parameters.number(*times, 2 * i).value_or(0.0);
      const double seconds = parameters.number(*times, 2 * i + 1).value_or(0.0);
      out.events.push_back(C3dEvent{contexts[i], labels[i], 60.0 * minutes + seconds});
    }
  } else {
    // Header words 151 (count, at most 18), 153-188 (times), 199-234 (4-character labels).
    const std::size_t count = std::min<std::size_t>(decoder.u16(300), 18);
    for (std::size_t i = 0; i < count; ++i) {
      std::string label(reinterpret_cast<const char*>(bytes.data() + 396 + 4 * i), 4);
      while (!label.empty() && (label.back() == ' ' || label.back() == '\0')) {
        label.pop_back();
      }
      out.events.push_back(C3dEvent{"", label, decoder.f32(304 + 4 * i)});
    }
  }
  return out;
}

}  // namespace markerfill::formats
