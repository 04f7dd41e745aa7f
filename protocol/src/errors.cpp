#include "markerfill/protocol/errors.hpp"

namespace markerfill::protocol {

const char* to_string(DecodeError error) {
  switch (error) {
    case DecodeError::too_short:
      return "too_short";
    case DecodeError::bad_magic:
      return "bad_magic";
    case DecodeError::unsupported_version:
      return "unsupported_version";
    case DecodeError::unknown_type:
      return "unknown_type";
    case DecodeError::bad_flags:
      return "bad_flags";
    case DecodeError::bad_length:
      return "bad_length";
    case DecodeError::bad_name:
      return "bad_name";
    case DecodeError::bad_padding:
      return "bad_padding";
    case DecodeError::marker_count_mismatch:
      return "marker_count_mismatch";
    case DecodeError::bad_state:
      return "bad_state";
    case DecodeError::bad_json:
      return "bad_json";
    case DecodeError::bad_field:
      return "bad_field";
    case DecodeError::too_large:
      return "too_large";
    case DecodeError::unexpected_type:
      return "unexpected_type";
    case DecodeError::bad_predictor:
      return "bad_predictor";
  }
  return "unknown_error";
}

const char* to_string(EncodeError error) {
  switch (error) {
    case EncodeError::bad_name:
      return "bad_name";
    case EncodeError::size_mismatch:
      return "size_mismatch";
    case EncodeError::bad_state:
      return "bad_state";
    case EncodeError::bad_predictor:
      return "bad_predictor";
    case EncodeError::bad_field:
      return "bad_field";
    case EncodeError::too_large:
      return "too_large";
  }
  return "unknown_error";
}

}  // namespace markerfill::protocol
