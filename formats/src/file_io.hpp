#pragma once

// Whole-file reads and writes for the format readers / writers. Internal to markerfill_formats.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "markerfill/formats/result.hpp"

namespace markerfill::formats::detail {

// Files larger than this are refused before anything is allocated.
inline constexpr std::uintmax_t kMaxFileBytes = std::uintmax_t{4} << 30;

Result<std::vector<std::uint8_t>> read_file_bytes(const std::filesystem::path& path);
Result<std::string> read_file_text(const std::filesystem::path& path);

// A whole file's bytes, memory-mapped read-only when the system allows it (no copy of the
// page cache into a buffer of our own), else read into a string.
class FileText {
 public:
  FileText() = default;
  explicit FileText(std::string text) : owned_(std::move(text)), view_(owned_) {}
  FileText(const void* mapped, std::size_t size);
  FileText(const FileText&) = delete;
  FileText& operator=(const FileText&) = delete;
  FileText(FileText&& other) noexcept;
  FileText& operator=(FileText&& other) noexcept;
  ~FileText();
  [[nodiscard]] std::string_view view() const { return view_; }

 private:
  std::string owned_;
  const void* mapped_ = nullptr;
  std::size_t mapped_size_ = 0;
  std::string_view view_;
};

Result<FileText> map_file_text(const std::filesystem::path& path);

// Writes to "<path>.partial" and renames it over `path`, so a failed write never leaves a
// half-written file under the requested name.
Result<void> write_file(const std::filesystem::path& path, std::string_view bytes);
// The same with the bytes given in pieces, written one after the other.
Result<void> write_file(const std::filesystem::path& path,
                        const std::vector<std::string_view>& pieces);

// Appends bytes to the file being written; false once a write has failed.
using ByteSink = std::function<bool(std::string_view bytes)>;
// The same with the bytes produced as they are written: `produce` calls the sink (from any one
// thread at a time) and returns false when it failed or gave up.
Result<void> write_file(const std::filesystem::path& path,
                        const std::function<bool(const ByteSink&)>& produce);

}  // namespace markerfill::formats::detail
