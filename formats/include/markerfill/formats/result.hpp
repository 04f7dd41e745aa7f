#pragma once

#include <cassert>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <variant>

namespace markerfill::formats {

// Why a read or write failed. `message` is one line: "<file>: <problem>".
struct IoError {
  std::string message;
};

// Builds an IoError "<source>: <problem>"; line breaks in either part become spaces so the
// message stays on one line.
IoError io_error(std::string_view source, std::string_view problem);

// Either a value or an IoError. Readers and writers return this instead of throwing.
template <class T>
class [[nodiscard]] Result {
 public:
  Result(T value) : storage_(std::in_place_index<0>, std::move(value)) {}    // NOLINT: implicit
  Result(IoError error) : storage_(std::in_place_index<1>, std::move(error)) {}  // NOLINT

  [[nodiscard]] bool ok() const noexcept { return storage_.index() == 0; }
  explicit operator bool() const noexcept { return ok(); }

  // Precondition for the value accessors: ok(). For error(): !ok().
  [[nodiscard]] T& value() & {
    assert(ok());
    return *std::get_if<0>(&storage_);
  }
  [[nodiscard]] const T& value() const& {
    assert(ok());
    return *std::get_if<0>(&storage_);
  }
  [[nodiscard]] T&& value() && {
    assert(ok());
    return std::move(*std::get_if<0>(&storage_));
  }
  [[nodiscard]] const IoError& error() const {
    assert(!ok());
    return *std::get_if<1>(&storage_);
  }

  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }

 private:
  std::variant<T, IoError> storage_;
};

// Success or an IoError, for operations that produce no value (writers).
template <>
class [[nodiscard]] Result<void> {
 public:
  Result() = default;
  Result(IoError error) : error_(std::move(error)) {}  // NOLINT: implicit

  [[nodiscard]] bool ok() const noexcept { return !error_.has_value(); }
  explicit operator bool() const noexcept { return ok(); }
  [[nodiscard]] const IoError& error() const {
    assert(!ok());
    return *error_;
  }

 private:
  std::optional<IoError> error_;
};

}  // namespace markerfill::formats
