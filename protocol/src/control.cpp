#include "markerfill/protocol/control.hpp"

#include "json_body.hpp"

namespace markerfill::protocol {

const char* to_string(ControlRequest request) {
  switch (request) {
    case ControlRequest::metadata:
      return "metadata";
    case ControlRequest::status:
      return "status";
  }
  return "invalid";
}

std::optional<ControlRequest> parse_control_request(std::string_view text) {
  for (ControlRequest r : {ControlRequest::metadata, ControlRequest::status}) {
    if (text == to_string(r)) return r;
  }
  return std::nullopt;
}

EncodeStatus encode(const ControlMessage& message, std::vector<std::byte>& out,
                    const EncodeOptions& options) {
  if (!parse_control_request(to_string(message.request)) || !message.args.is_object()) {
    return EncodeError::bad_field;
  }
  const nlohmann::json body = {{"request", to_string(message.request)}, {"args", message.args}};
  return detail::encode_json_message(MessageType::control, message.stream, body, out, options);
}

DecodeResult<ControlMessage> decode_control(std::span<const std::byte> bytes,
                                            const DecodeOptions& options) {
  DecodeResult<detail::JsonMessage> decoded =
      detail::decode_json_message(bytes, MessageType::control, options);
  if (!decoded) return decoded.error();
  const nlohmann::json& body = decoded->body;
  ControlMessage message;
  message.stream.assign(decoded->header.stream);
  std::string request;
  if (!detail::read_string(body, "request", true, request) ||
      !detail::read_object(body, "args", false, message.args)) {
    return DecodeError::bad_field;
  }
  const std::optional<ControlRequest> parsed = parse_control_request(request);
  if (!parsed) return DecodeError::bad_field;
  message.request = *parsed;
  return message;
}

}  // namespace markerfill::protocol
