#pragma once

#include <cstddef>
#include <span>
#include <variant>
#include <vector>

#include "markerfill/protocol/control.hpp"
#include "markerfill/protocol/end_of_stream.hpp"
#include "markerfill/protocol/errors.hpp"
#include "markerfill/protocol/frame.hpp"
#include "markerfill/protocol/header.hpp"
#include "markerfill/protocol/metadata.hpp"
#include "markerfill/protocol/status.hpp"

namespace markerfill::protocol {

using Message =
    std::variant<FrameMessage, MetadataMessage, EndOfStreamMessage, StatusMessage, ControlMessage>;

[[nodiscard]] MessageType message_type(const Message& message);

// Decodes any message type. Allocates a fresh Message: for frames on the hot path use
// peek_header + decode_frame_into instead.
[[nodiscard]] DecodeResult<Message> decode(std::span<const std::byte> bytes,
                                           const DecodeOptions& options = {});

EncodeStatus encode(const Message& message, std::vector<std::byte>& out,
                    const EncodeOptions& options = {});

}  // namespace markerfill::protocol
