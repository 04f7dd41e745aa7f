#pragma once

#include <cassert>
#include <optional>
#include <string>
#include <type_traits>
#include <utility>
#include <variant>

namespace markerfill {

// The one error convention of every layer: a value of T, or the typed error E that prevented
// it (an enum such as protocol::DecodeError, or a struct carrying a one-line message such as
// formats::IoError or Error). Functions that can fail return this instead of throwing; it is
// std::expected's shape (C++23) cut down to what we use, so it can become an alias later.
// Both `return value;` and `return error;` convert implicitly, which needs T and E distinct.
template <class T, class E>
class [[nodiscard]] Expected {
  static_assert(!std::is_same_v<std::remove_cv_t<T>, std::remove_cv_t<E>>,
                "Expected<T, E> needs distinct T and E");

 public:
  using value_type = T;
  using error_type = E;

  Expected(T value) : storage_(std::in_place_index<0>, std::move(value)) {}  // NOLINT: implicit
  Expected(E error) : storage_(std::in_place_index<1>, std::move(error)) {}  // NOLINT: implicit

  [[nodiscard]] bool has_value() const noexcept { return storage_.index() == 0; }
  [[nodiscard]] bool ok() const noexcept { return has_value(); }
  explicit operator bool() const noexcept { return has_value(); }

  // Preconditions: has_value() for the value accessors, !has_value() for error().
  [[nodiscard]] T& value() & {
    assert(has_value());
    return *std::get_if<0>(&storage_);
  }
  [[nodiscard]] const T& value() const& {
    assert(has_value());
    return *std::get_if<0>(&storage_);
  }
  [[nodiscard]] T&& value() && {
    assert(has_value());
    return std::move(*std::get_if<0>(&storage_));
  }
  [[nodiscard]] const E& error() const& {
    assert(!has_value());
    return *std::get_if<1>(&storage_);
  }

  [[nodiscard]] T& operator*() & { return value(); }
  [[nodiscard]] const T& operator*() const& { return value(); }
  [[nodiscard]] T&& operator*() && { return std::move(*this).value(); }
  [[nodiscard]] T* operator->() { return &value(); }
  [[nodiscard]] const T* operator->() const { return &value(); }

  friend bool operator==(const Expected&, const Expected&) = default;

 private:
  std::variant<T, E> storage_;
};

// Success, or the typed error E (operations that produce no value).
template <class E>
class [[nodiscard]] Expected<void, E> {
 public:
  using value_type = void;
  using error_type = E;

  Expected() = default;
  Expected(E error) : error_(std::move(error)) {}  // NOLINT: implicit

  [[nodiscard]] bool has_value() const noexcept { return !error_.has_value(); }
  [[nodiscard]] bool ok() const noexcept { return has_value(); }
  explicit operator bool() const noexcept { return has_value(); }
  [[nodiscard]] const E& error() const& {
    assert(!has_value());
    return *error_;
  }

  friend bool operator==(const Expected&, const Expected&) = default;

 private:
  std::optional<E> error_;
};

// The error of layers whose failures are reported, not branched on: one line for the user
// (configuration, key files, sockets, command-line values). Typed enums stay where callers
// act on the kind (protocol::DecodeError, the daemon's rejection reasons).
struct Error {
  std::string message;

  friend bool operator==(const Error&, const Error&) = default;
};

}  // namespace markerfill
