#include "markerfill/formats/result.hpp"

namespace markerfill::formats {

namespace {

void append_one_line(std::string& out, std::string_view text) {
  for (char c : text) {
    out.push_back(c == '\n' || c == '\r' ? ' ' : c);
  }
}

}  // namespace

IoError io_error(std::string_view source, std::string_view problem) {
  IoError error;
  error.message.reserve(source.size() + problem.size() + 2);
  append_one_line(error.message, source);
  error.message += ": ";
  append_one_line(error.message, problem);
  return error;
}

}  // namespace markerfill::formats
