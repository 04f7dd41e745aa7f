#include "markerfill/app/occlusion.hpp"

#include <charconv>
#include <limits>
#include <optional>
#include <random>

namespace markerfill::app {

namespace {

std::vector<std::string_view> split(std::string_view text, char separator) {
  std::vector<std::string_view> parts;
  std::size_t begin = 0;
  while (true) {
    const std::size_t end = text.find(separator, begin);
    if (end == std::string_view::npos) {
      parts.push_back(text.substr(begin));
      return parts;
    }
    parts.push_back(text.substr(begin, end - begin));
    begin = end + 1;
  }
}

std::string_view trim(std::string_view text) {
  while (!text.empty() && (text.front() == ' ' || text.front() == '\t')) text.remove_prefix(1);
  while (!text.empty() && (text.back() == ' ' || text.back() == '\t')) text.remove_suffix(1);
  return text;
}

// A whole decimal integer (optional leading '-'), nothing else.
std::optional<std::int64_t> parse_integer(std::string_view text) {
  text = trim(text);
  std::int64_t value = 0;
  const char* const end = text.data() + text.size();
  const std::from_chars_result result = std::from_chars(text.data(), end, value);
  if (text.empty() || result.ec != std::errc{} || result.ptr != end) return std::nullopt;
  return value;
}

std::string quoted(std::string_view text) {
  std::string out;
  out.reserve(text.size() + 2);
  out += '\'';
  out += text;
  out += '\'';
  return out;
}

// Uniform in [0, bound) from a 64-bit engine, by rejection (no modulo bias, and unlike
// std::uniform_int_distribution the same on every standard library).
std::int64_t uniform_below(std::mt19937_64& engine, std::int64_t bound) {
  const std::uint64_t n = static_cast<std::uint64_t>(bound);
  const std::uint64_t limit =
      std::numeric_limits<std::uint64_t>::max() - std::numeric_limits<std::uint64_t>::max() % n;
  std::uint64_t draw = engine();
  while (draw >= limit) draw = engine();
  return static_cast<std::int64_t>(draw % n);
}

std::optional<std::string> check_extent(std::string_view item, std::int64_t start,
                                        std::int64_t length, std::int64_t frame_count) {
  if (start < 0) return "occlusion " + quoted(item) + ": start must be >= 0";
  if (length < 1) return "occlusion " + quoted(item) + ": length must be >= 1 frame";
  if (start >= frame_count || length > frame_count - start) {
    return "occlusion " + quoted(item) + ": frames " + std::to_string(start) + ".." +
           std::to_string(start + length - 1) + " are outside the recording (" +
           std::to_string(frame_count) + " frames)";
  }
  return std::nullopt;
}

}  // namespace

OcclusionParse parse_occlusion_spec(std::string_view spec, const std::vector<std::string>& labels,
                                    std::int64_t frame_count) {
  std::vector<OcclusionGap> gaps;
  if (trim(spec).empty()) return gaps;
  const std::int64_t marker_count = static_cast<std::int64_t>(labels.size());
  for (std::string_view raw_item : split(spec, ',')) {
    const std::string_view item = trim(raw_item);
    const std::vector<std::string_view> fields = split(item, ':');
    if (fields.size() < 3) {
      return "occlusion " + quoted(item) + ": expected marker:start:length or random:N:LEN[:SEED]";
    }
    if (trim(fields[0]) == "random") {
      if (fields.size() > 4) {
        return "occlusion " + quoted(item) + ": expected random:N:LEN[:SEED]";
      }
      const std::optional<std::int64_t> count = parse_integer(fields[1]);
      const std::optional<std::int64_t> length = parse_integer(fields[2]);
      const std::optional<std::int64_t> seed =
          fields.size() == 4 ? parse_integer(fields[3]) : std::optional<std::int64_t>(1);
      if (!count || !length || !seed) {
        return "occlusion " + quoted(item) + ": N, LEN and SEED must be integers";
      }
      if (*count < 1) return "occlusion " + quoted(item) + ": N must be >= 1";
      if (*length < 1) return "occlusion " + quoted(item) + ": LEN must be >= 1 frame";
      if (marker_count == 0) return "occlusion " + quoted(item) + ": the recording has no markers";
      if (*length > frame_count) {
        return "occlusion " + quoted(item) + ": LEN is longer than the recording (" +
               std::to_string(frame_count) + " frames)";
      }
      std::mt19937_64 engine(static_cast<std::uint64_t>(*seed));
      for (std::int64_t k = 0; k < *count; ++k) {
        OcclusionGap gap;
        gap.marker = static_cast<std::ptrdiff_t>(uniform_below(engine, marker_count));
        gap.start_frame = uniform_below(engine, frame_count - *length + 1);
        gap.length_frames = *length;
        gaps.push_back(gap);
      }
      continue;
    }
    // The marker is everything before the last two fields, so labels may contain ':'.
    const std::size_t start_colon = item.rfind(':', item.rfind(':') - 1);
    const std::string_view marker_text = trim(item.substr(0, start_colon));
    const std::optional<std::int64_t> start = parse_integer(fields[fields.size() - 2]);
    const std::optional<std::int64_t> length = parse_integer(fields.back());
    if (!start || !length) {
      return "occlusion " + quoted(item) + ": start and length must be integers";
    }
    std::optional<std::ptrdiff_t> marker;
    for (std::size_t m = 0; m < labels.size(); ++m) {
      if (labels[m] == marker_text) {
        marker = static_cast<std::ptrdiff_t>(m);
        break;
      }
    }
    if (!marker) {
      const std::optional<std::int64_t> index = parse_integer(marker_text);
      if (!index) {
        return "occlusion " + quoted(item) + ": no marker labelled " + quoted(marker_text);
      }
      if (*index < 0 || *index >= marker_count) {
        return "occlusion " + quoted(item) + ": marker index " + std::to_string(*index) +
               " is out of range (" + std::to_string(marker_count) + " markers)";
      }
      marker = static_cast<std::ptrdiff_t>(*index);
    }
    if (std::optional<std::string> problem = check_extent(item, *start, *length, frame_count)) {
      return *std::move(problem);
    }
    gaps.push_back(OcclusionGap{*marker, *start, *length});
  }
  return gaps;
}

void apply_occlusion(engine::FrameMatrix& positions, const std::vector<OcclusionGap>& gaps) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (const OcclusionGap& gap : gaps) {
    positions.block(gap.start_frame, 3 * gap.marker, gap.length_frames, 3).setConstant(nan);
  }
}

std::string describe_gap(const OcclusionGap& gap, const std::vector<std::string>& labels) {
  std::string text;
  if (gap.marker < static_cast<std::ptrdiff_t>(labels.size())) {
    text = labels[static_cast<std::size_t>(gap.marker)];
  } else {
    text = '#';
    text += std::to_string(gap.marker);
  }
  return text + " frames " + std::to_string(gap.start_frame) + ".." +
         std::to_string(gap.start_frame + gap.length_frames - 1) + " (" +
         std::to_string(gap.length_frames) + ")";
}

}  // namespace markerfill::app
