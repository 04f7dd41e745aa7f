#include "markerfill/bridges/qtm_protocol.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <utility>

namespace markerfill::bridges::qtm {

namespace {

// The wire is little-endian, as is every host this builds for.
template <class T>
void put(std::vector<std::byte>& out, std::size_t offset, T value) {
  std::memcpy(out.data() + offset, &value, sizeof(T));
}

template <class T>
T get(std::span<const std::byte> bytes, std::size_t offset) {
  T value;
  std::memcpy(&value, bytes.data() + offset, sizeof(T));
  return value;
}

void begin_packet(PacketType type, std::size_t payload_bytes, std::vector<std::byte>& out) {
  out.resize(header_bytes + payload_bytes);
  put(out, 0, static_cast<std::uint32_t>(out.size()));
  put(out, 4, static_cast<std::uint32_t>(type));
}

std::string lower(std::string_view text) {
  std::string out(text);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

std::vector<std::string_view> words(std::string_view text) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (i < text.size()) {
    while (i < text.size() && (text[i] == ' ' || text[i] == '\t')) ++i;
    const std::size_t start = i;
    while (i < text.size() && text[i] != ' ' && text[i] != '\t') ++i;
    if (i > start) out.push_back(text.substr(start, i - start));
  }
  return out;
}

std::optional<std::uint32_t> positive_number(std::string_view text) {
  std::uint32_t value = 0;
  const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (error != std::errc{} || end != text.data() + text.size() || value == 0) return std::nullopt;
  return value;
}

// Reads the component list of GetCurrentFrame / StreamFrames; only 3D kinds are served.
Expected<std::uint8_t, std::string> components_of(std::span<const std::string_view> list) {
  std::uint8_t bits = 0;
  for (std::string_view word : list) {
    const std::string w = lower(word);
    if (w == "3d") {
      bits |= component_3d;
    } else if (w == "3dres") {
      bits |= component_3d_residual;
    } else if (w == "3dnolabels") {
      bits |= component_3d_no_labels;
    } else {
      return std::string("Component ") + std::string(word) + " is not available";
    }
  }
  if (bits == 0) return std::string("No data components requested");
  return bits;
}

void xml_escaped(std::string& out, std::string_view text) {
  for (char c : text) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      case '\'':
        out += "&apos;";
        break;
      default:
        out += c;
    }
  }
}

bool known_type(std::uint32_t type) {
  return type <= static_cast<std::uint32_t>(PacketType::none);
}

}  // namespace

const char* to_string(DecodeError error) {
  switch (error) {
    case DecodeError::bad_size:
      return "bad packet size";
    case DecodeError::bad_type:
      return "unknown packet type";
    case DecodeError::bad_string:
      return "text packet without its NUL or with control bytes";
    case DecodeError::truncated:
      return "truncated";
    case DecodeError::bad_count:
      return "bad count";
    case DecodeError::wrong_message:
      return "wrong packet type";
  }
  return "unknown error";
}

Result<std::optional<Packet>> next_packet(std::span<const std::byte> buffer,
                                          std::uint32_t max_packet_bytes) {
  if (buffer.size() < header_bytes) return std::optional<Packet>{};
  const auto size = get<std::uint32_t>(buffer, 0);
  const auto type = get<std::uint32_t>(buffer, 4);
  if (size < header_bytes || size > max_packet_bytes) return DecodeError::bad_size;
  if (!known_type(type)) return DecodeError::bad_type;
  if (buffer.size() < size) return std::optional<Packet>{};
  Packet packet;
  packet.type = static_cast<PacketType>(type);
  packet.payload = buffer.subspan(header_bytes, size - header_bytes);
  packet.size_bytes = size;
  return std::optional<Packet>{packet};
}

Result<std::string> packet_text(const Packet& packet) {
  if (packet.type != PacketType::command && packet.type != PacketType::error &&
      packet.type != PacketType::xml) {
    return DecodeError::wrong_message;
  }
  std::size_t end = packet.payload.size();
  // Clients terminate with one NUL; trailing padding NULs are tolerated.
  if (end == 0 || packet.payload[end - 1] != std::byte{0}) return DecodeError::bad_string;
  while (end > 0 && packet.payload[end - 1] == std::byte{0}) --end;
  std::string text(end, '\0');
  for (std::size_t i = 0; i < end; ++i) {
    const auto c = static_cast<unsigned char>(packet.payload[i]);
    if (c == 0 || (c < 0x20 && c != '\t' && c != '\n' && c != '\r')) return DecodeError::bad_string;
    text[i] = static_cast<char>(c);
  }
  return text;
}

Expected<Command, std::string> parse_command(std::string_view text) {
  const std::vector<std::string_view> w = words(text);
  if (w.empty()) return std::string("Empty command");
  const std::string verb = lower(w[0]);
  Command command;
  if (verb == "version") {
    command.kind = CommandKind::version;
    if (w.size() == 1) return command;
    if (w.size() != 2) return std::string("Version takes one argument");
    const std::string_view v = w[1];
    const std::size_t dot = v.find('.');
    if (dot == std::string_view::npos) return std::string("Version NOT supported");
    int major = 0;
    int minor = 0;
    const auto a = std::from_chars(v.data(), v.data() + dot, major);
    const auto b = std::from_chars(v.data() + dot + 1, v.data() + v.size(), minor);
    if (a.ec != std::errc{} || a.ptr != v.data() + dot || b.ec != std::errc{} ||
        b.ptr != v.data() + v.size() || major != major_version || minor < oldest_minor_version ||
        minor > newest_minor_version) {
      return std::string("Version NOT supported");
    }
    command.set_minor_version = minor;
    return command;
  }
  if (verb == "qtmversion" || verb == "byteorder" || verb == "getstate" || verb == "quit" ||
      verb == "disconnect") {
    if (w.size() != 1) return std::string(w[0]) + " takes no argument";
    command.kind = verb == "qtmversion"  ? CommandKind::qtm_version
                   : verb == "byteorder" ? CommandKind::byte_order
                   : verb == "getstate"  ? CommandKind::get_state
                                         : CommandKind::quit;
    return command;
  }
  if (verb == "getparameters") {
    command.kind = CommandKind::get_parameters;
    if (w.size() == 1) return std::string("Parameter type missing");
    for (std::size_t i = 1; i < w.size(); ++i) {
      const std::string p = lower(w[i]);
      if (p == "all") {
        command.parameters_all = true;
      } else if (p == "general") {
        command.parameters_general = true;
      } else if (p == "3d") {
        command.parameters_3d = true;
      } else if (p == "6d" || p == "analog" || p == "force" || p == "image" || p == "gazevector" ||
                 p == "eyetracker" || p == "skeleton" || p == "skeleton:global" ||
                 p == "calibration" || p == "timecode") {
        continue;  // nothing of these exists here: the XML simply has no such section
      } else {
        return std::string("Unknown parameter type ") + std::string(w[i]);
      }
    }
    return command;
  }
  if (verb == "getcurrentframe") {
    command.kind = CommandKind::get_current_frame;
    Expected<std::uint8_t, std::string> bits =
        components_of(std::span<const std::string_view>(w).subspan(1));
    if (!bits) return bits.error();
    command.components = *bits;
    return command;
  }
  if (verb == "streamframes") {
    if (w.size() < 2) return std::string("StreamFrames needs a rate and components");
    const std::string rate = lower(w[1]);
    if (rate == "stop") {
      if (w.size() != 2) return std::string("StreamFrames Stop takes no argument");
      command.kind = CommandKind::stream_frames_stop;
      return command;
    }
    command.kind = CommandKind::stream_frames;
    if (rate == "allframes") {
      command.rate.kind = StreamRate::Kind::all_frames;
    } else if (rate.rfind("frequency:", 0) == 0) {
      const std::optional<std::uint32_t> n = positive_number(std::string_view(rate).substr(10));
      if (!n) return std::string("Bad frequency in ") + std::string(w[1]);
      command.rate = {StreamRate::Kind::frequency, *n};
    } else if (rate.rfind("frequencydivisor:", 0) == 0) {
      const std::optional<std::uint32_t> n = positive_number(std::string_view(rate).substr(17));
      if (!n) return std::string("Bad frequency divisor in ") + std::string(w[1]);
      command.rate = {StreamRate::Kind::frequency_divisor, *n};
    } else {
      return std::string("Bad stream rate ") + std::string(w[1]);
    }
    std::size_t first_component = 2;
    if (first_component < w.size() && lower(w[first_component]).rfind("udp", 0) == 0) {
      return std::string("UDP streaming is not available; use TCP");
    }
    Expected<std::uint8_t, std::string> bits =
        components_of(std::span<const std::string_view>(w).subspan(first_component));
    if (!bits) return bits.error();
    command.components = *bits;
    return command;
  }
  return std::string("Parse error");
}

std::string parameters_xml(const Parameters& parameters, bool general, bool three_d,
                           int minor_version) {
  std::string xml = "<QTM_Parameters_Ver_1." + std::to_string(minor_version) + ">\n";
  if (general) {
    char frequency[32];
    std::snprintf(frequency, sizeof frequency, "%.0f", std::round(parameters.frequency_hz));
    // Every element Qualisys' SDKs require of a General section, with neutral values: no
    // cameras, no triggers, no external time base.
    xml += "  <General>\n    <Frequency>";
    xml += frequency;
    xml +=
        "</Frequency>\n"
        "    <Capture_Time>0</Capture_Time>\n"
        "    <Start_On_External_Trigger>False</Start_On_External_Trigger>\n"
        "    <Start_On_Trigger_NO>False</Start_On_Trigger_NO>\n"
        "    <Start_On_Trigger_NC>False</Start_On_Trigger_NC>\n"
        "    <Start_On_Trigger_Software>False</Start_On_Trigger_Software>\n"
        "    <External_Time_Base>\n"
        "      <Enabled>False</Enabled>\n"
        "      <Signal_Source>Control port</Signal_Source>\n"
        "      <Signal_Mode>Periodic</Signal_Mode>\n"
        "      <Frequency_Multiplier>1</Frequency_Multiplier>\n"
        "      <Frequency_Divisor>1</Frequency_Divisor>\n"
        "      <Frequency_Tolerance>1000</Frequency_Tolerance>\n"
        "      <Nominal_Frequency>None</Nominal_Frequency>\n"
        "      <Signal_Edge>Negative</Signal_Edge>\n"
        "      <Signal_Shutter_Delay>0</Signal_Shutter_Delay>\n"
        "      <Non_Periodic_Timeout>1</Non_Periodic_Timeout>\n"
        "    </External_Time_Base>\n"
        "    <External_Timestamp>\n"
        "      <Enabled>False</Enabled>\n"
        "      <Type>Camera time</Type>\n"
        "      <Frequency>0</Frequency>\n"
        "    </External_Timestamp>\n";
    for (const char* tag :
         {"Processing_Actions", "RealTime_Processing_Actions", "Reprocessing_Actions"}) {
      const bool realtime = std::strcmp(tag, "RealTime_Processing_Actions") == 0;
      xml += "    <";
      xml += tag;
      xml +=
          ">\n"
          "      <PreProcessing2D>False</PreProcessing2D>\n"
          "      <Tracking>3D</Tracking>\n";
      if (!realtime) {
        xml +=
            "      <TwinSystemMerge>False</TwinSystemMerge>\n"
            "      <SplineFill>False</SplineFill>\n";
      }
      xml +=
          "      <AIM>False</AIM>\n"
          "      <Track6DOF>False</Track6DOF>\n"
          "      <ForceData>False</ForceData>\n"
          "      <GazeVector>False</GazeVector>\n";
      if (!realtime) {
        xml +=
            "      <ExportTSV>False</ExportTSV>\n"
            "      <ExportC3D>False</ExportC3D>\n"
            "      <ExportMatlabFile>False</ExportMatlabFile>\n"
            "      <ExportAviFile>False</ExportAviFile>\n";
      }
      xml += "    </";
      xml += tag;
      xml += ">\n";
    }
    xml += "  </General>\n";
  }
  if (three_d) {
    xml += "  <The_3D>\n    <AxisUpwards>";
    xml_escaped(xml, parameters.axis_upwards);
    xml +=
        "</AxisUpwards>\n"
        "    <CalibrationTime>1970-01-01 00:00:00</CalibrationTime>\n"
        "    <Labels>";
    xml += std::to_string(parameters.labels.size());
    xml += "</Labels>\n";
    for (const std::string& label : parameters.labels) {
      xml += "    <Label>\n      <Name>";
      xml_escaped(xml, label);
      xml +=
          "</Name>\n"
          "      <RGBColor>16777215</RGBColor>\n"
          "      <Trajectory_Type>Measured</Trajectory_Type>\n"
          "    </Label>\n";
    }
    xml += "    <Bones></Bones>\n  </The_3D>\n";
  }
  xml += "</QTM_Parameters_Ver_1." + std::to_string(minor_version) + ">";
  return xml;
}

namespace {

// The text of the first <tag>...</tag> inside `within`, or nullopt.
std::optional<std::string_view> element(std::string_view within, std::string_view tag,
                                        std::size_t* end_at = nullptr) {
  std::string open = "<";
  open.append(tag).append(">");
  std::string close = "</";
  close.append(tag).append(">");
  const std::size_t a = within.find(open);
  if (a == std::string_view::npos) return std::nullopt;
  const std::size_t b = within.find(close, a + open.size());
  if (b == std::string_view::npos) return std::nullopt;
  if (end_at != nullptr) *end_at = b + close.size();
  return within.substr(a + open.size(), b - a - open.size());
}

std::string unescaped(std::string_view text) {
  std::string out;
  for (std::size_t i = 0; i < text.size(); ++i) {
    if (text[i] != '&') {
      out += text[i];
      continue;
    }
    static constexpr std::pair<std::string_view, char> entities[] = {
        {"&amp;", '&'}, {"&lt;", '<'}, {"&gt;", '>'}, {"&quot;", '"'}, {"&apos;", '\''}};
    bool matched = false;
    for (const auto& [name, c] : entities) {
      if (text.substr(i, name.size()) == name) {
        out += c;
        i += name.size() - 1;
        matched = true;
        break;
      }
    }
    if (!matched) out += '&';
  }
  return out;
}

std::string_view trimmed(std::string_view s) {
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.front()))) s.remove_prefix(1);
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.remove_suffix(1);
  return s;
}

}  // namespace

std::optional<Parameters> parse_parameters_xml(std::string_view xml) {
  Parameters p;
  p.axis_upwards.clear();
  if (const auto general = element(xml, "General")) {
    if (const auto f = element(*general, "Frequency")) {
      const std::string text(trimmed(*f));
      char* end = nullptr;
      const double v = std::strtod(text.c_str(), &end);
      if (end != text.c_str() && std::isfinite(v) && v > 0.0) p.frequency_hz = v;
    }
  }
  const auto three_d = element(xml, "The_3D");
  if (!three_d) return std::nullopt;
  if (const auto axis = element(*three_d, "AxisUpwards")) p.axis_upwards = trimmed(*axis);
  const auto count = element(*three_d, "Labels");
  if (!count) return std::nullopt;
  std::size_t expected = 0;
  const std::string_view c = trimmed(*count);
  if (std::from_chars(c.data(), c.data() + c.size(), expected).ptr != c.data() + c.size()) {
    return std::nullopt;
  }
  std::string_view rest = *three_d;
  while (true) {
    std::size_t end = 0;
    const auto label = element(rest, "Label", &end);
    if (!label) break;
    const auto name = element(*label, "Name");
    if (!name) return std::nullopt;
    p.labels.push_back(unescaped(*name));
    rest.remove_prefix(end);
    if (p.labels.size() > expected) return std::nullopt;
  }
  if (p.labels.size() != expected) return std::nullopt;
  return p;
}

void encode_text_packet(PacketType type, std::string_view text, std::vector<std::byte>& out) {
  begin_packet(type, text.size() + 1, out);
  if (!text.empty()) std::memcpy(out.data() + header_bytes, text.data(), text.size());
  out.back() = std::byte{0};
}

void encode_event(Event event, std::vector<std::byte>& out) {
  begin_packet(PacketType::event, 1, out);
  out[header_bytes] = static_cast<std::byte>(event);
}

void encode_no_more_data(std::vector<std::byte>& out) {
  begin_packet(PacketType::no_more_data, 0, out);
}

void encode_data(const DataFrame& frame, std::uint8_t components, std::vector<std::byte>& out) {
  const std::size_t markers = frame.xyz_mm.size() / 3;
  constexpr std::size_t component_header = 16;  // size, type, marker count, two drop rates
  const std::size_t with_3d = (components & component_3d) ? component_header + 12 * markers : 0;
  const std::size_t with_res =
      (components & component_3d_residual) ? component_header + 16 * markers : 0;
  const std::size_t with_nolabels =
      (components & component_3d_no_labels) ? component_header + 16 * markers : 0;
  const std::uint32_t count =
      (with_3d ? 1U : 0U) + (with_res ? 1U : 0U) + (with_nolabels ? 1U : 0U);
  begin_packet(PacketType::data, 16 + with_3d + with_res + with_nolabels, out);
  put(out, 8, frame.timestamp_us);
  put(out, 16, frame.frame_number);
  put(out, 20, count);
  std::size_t at = 24;
  auto component = [&](ComponentType type, std::size_t bytes) {
    put(out, at, static_cast<std::uint32_t>(bytes));
    put(out, at + 4, static_cast<std::uint32_t>(type));
    put(out, at + 8, static_cast<std::uint32_t>(markers));
    put(out, at + 12, std::uint16_t{0});
    put(out, at + 14, std::uint16_t{0});
    at += component_header;
  };
  auto residual = [&](std::size_t k) {
    return k < frame.residual_mm.size() ? frame.residual_mm[k] : std::nanf("");
  };
  if (with_3d) {
    component(ComponentType::three_d, with_3d);
    if (markers > 0) std::memcpy(out.data() + at, frame.xyz_mm.data(), 12 * markers);
    at += 12 * markers;
  }
  if (with_res) {
    component(ComponentType::three_d_residual, with_res);
    for (std::size_t k = 0; k < markers; ++k) {
      std::memcpy(out.data() + at, frame.xyz_mm.data() + 3 * k, 12);
      put(out, at + 12, residual(k));
      at += 16;
    }
  }
  if (with_nolabels) {
    component(ComponentType::three_d_no_labels, with_nolabels);
    for (std::size_t k = 0; k < markers; ++k) {
      std::memcpy(out.data() + at, frame.xyz_mm.data() + 3 * k, 12);
      put(out, at + 12, static_cast<std::uint32_t>(k + 1));
      at += 16;
    }
  }
}

Result<DecodedFrame> decode_data(const Packet& packet) {
  if (packet.type != PacketType::data) return DecodeError::wrong_message;
  const std::span<const std::byte> p = packet.payload;
  if (p.size() < 16) return DecodeError::truncated;
  DecodedFrame frame;
  frame.timestamp_us = get<std::uint64_t>(p, 0);
  frame.frame_number = get<std::uint32_t>(p, 8);
  const auto count = get<std::uint32_t>(p, 12);
  std::size_t at = 16;
  for (std::uint32_t c = 0; c < count; ++c) {
    if (p.size() - at < 8) return DecodeError::truncated;
    const auto size = get<std::uint32_t>(p, at);
    const auto type = get<std::uint32_t>(p, at + 4);
    if (size < 8 || size > p.size() - at) return DecodeError::bad_count;
    const std::span<const std::byte> body = p.subspan(at, size);
    at += size;
    const bool plain = type == static_cast<std::uint32_t>(ComponentType::three_d);
    const bool res = type == static_cast<std::uint32_t>(ComponentType::three_d_residual);
    if (!plain && !res) continue;
    if ((plain && frame.has_3d) || (res && frame.has_residual)) return DecodeError::bad_count;
    if (body.size() < 16) return DecodeError::truncated;
    const auto markers = get<std::uint32_t>(body, 8);
    const std::size_t stride = plain ? 12 : 16;
    if (markers > (body.size() - 16) / stride || body.size() != 16 + stride * markers) {
      return DecodeError::bad_count;
    }
    // Both components describe the same markers; they must agree on how many.
    if ((frame.has_3d || frame.has_residual) && frame.xyz_mm.size() != 3 * std::size_t{markers}) {
      return DecodeError::bad_count;
    }
    frame.xyz_mm.resize(3 * std::size_t{markers});
    if (res) frame.residual_mm.resize(markers);
    for (std::size_t k = 0; k < markers; ++k) {
      const std::size_t o = 16 + stride * k;
      for (std::size_t a = 0; a < 3; ++a) frame.xyz_mm[3 * k + a] = get<float>(body, o + 4 * a);
      if (res) frame.residual_mm[k] = get<float>(body, o + 12);
    }
    (plain ? frame.has_3d : frame.has_residual) = true;
  }
  if (at != p.size()) return DecodeError::bad_count;
  return frame;
}

Result<Event> decode_event(const Packet& packet) {
  if (packet.type != PacketType::event) return DecodeError::wrong_message;
  if (packet.payload.size() != 1) return DecodeError::truncated;
  const auto value = static_cast<std::uint8_t>(packet.payload[0]);
  if (value == 0 || value > 16) return DecodeError::bad_count;
  return static_cast<Event>(value);
}

}  // namespace markerfill::bridges::qtm
