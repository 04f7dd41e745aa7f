#include "file_io.hpp"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <memory>
#include <new>
#include <system_error>
#include <utility>

namespace markerfill::formats::detail {

namespace {

struct FileCloser {
  void operator()(std::FILE* file) const { std::fclose(file); }
};
using FilePtr = std::unique_ptr<std::FILE, FileCloser>;

std::string errno_text(int error) {
  return std::strerror(error);
}

// Reads the whole file into `out` (vector<uint8_t> or string).
template <class Buffer>
Result<void> read_into(const std::filesystem::path& path, Buffer& out) {
  const std::string name = path.string();
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) {
    return io_error(name, "is a directory, not a file");
  }
  errno = 0;
  FilePtr file(std::fopen(name.c_str(), "rb"));
  if (!file) {
    return io_error(name, "cannot open for reading: " + errno_text(errno));
  }
  const std::uintmax_t size = std::filesystem::file_size(path, ec);
  if (!ec && size > kMaxFileBytes) {
    return io_error(name, "file is too large (" + std::to_string(size) + " bytes)");
  }
  try {
    out.clear();
    if (!ec) {
      out.reserve(static_cast<std::size_t>(size));
    }
    if (!ec) {
      // One read into place for a regular file; whatever follows (a file still growing) in
      // chunks below.
      out.resize(static_cast<std::size_t>(size));
      const std::size_t got = std::fread(out.data(), 1, out.size(), file.get());
      out.resize(got);
      if (got < static_cast<std::size_t>(size)) {
        if (std::ferror(file.get()) != 0) {
          return io_error(name, "read error: " + errno_text(errno));
        }
        return {};
      }
    }
    char chunk[1 << 16];
    while (true) {
      const std::size_t got = std::fread(chunk, 1, sizeof chunk, file.get());
      if (got > 0) {
        if (out.size() + got > kMaxFileBytes) {
          return io_error(name, "file is too large");
        }
        out.insert(out.end(), chunk, chunk + got);
      }
      if (got < sizeof chunk) {
        if (std::ferror(file.get()) != 0) {
          return io_error(name, "read error: " + errno_text(errno));
        }
        break;
      }
    }
  } catch (const std::bad_alloc&) {
    return io_error(name, "out of memory while reading the file");
  }
  return {};
}

}  // namespace

Result<std::vector<std::uint8_t>> read_file_bytes(const std::filesystem::path& path) {
  std::vector<std::uint8_t> bytes;
  Result<void> status = read_into(path, bytes);
  if (!status) {
    return status.error();
  }
  return bytes;
}

Result<std::string> read_file_text(const std::filesystem::path& path) {
  std::string text;
  Result<void> status = read_into(path, text);
  if (!status) {
    return status.error();
  }
  return text;
}

FileText::FileText(const void* mapped, std::size_t size)
    : mapped_(mapped), mapped_size_(size), view_(static_cast<const char*>(mapped), size) {}

FileText::FileText(FileText&& other) noexcept
    : owned_(std::move(other.owned_)),
      mapped_(std::exchange(other.mapped_, nullptr)),
      mapped_size_(std::exchange(other.mapped_size_, 0)) {
  view_ = mapped_ != nullptr ? std::string_view(static_cast<const char*>(mapped_), mapped_size_)
                             : std::string_view(owned_);
  other.view_ = {};
}

FileText& FileText::operator=(FileText&& other) noexcept {
  if (this != &other) {
    this->~FileText();
    new (this) FileText(std::move(other));
  }
  return *this;
}

FileText::~FileText() {
  if (mapped_ != nullptr) munmap(const_cast<void*>(mapped_), mapped_size_);
  mapped_ = nullptr;
}

Result<FileText> map_file_text(const std::filesystem::path& path) {
  const std::string name = path.string();
  const int fd = ::open(name.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd >= 0) {
    struct stat info {};
    if (::fstat(fd, &info) == 0 && S_ISREG(info.st_mode) && info.st_size > 0 &&
        static_cast<std::uintmax_t>(info.st_size) <= kMaxFileBytes) {
      const auto size = static_cast<std::size_t>(info.st_size);
      void* mapped = ::mmap(nullptr, size, PROT_READ, MAP_PRIVATE | MAP_POPULATE, fd, 0);
      ::close(fd);
      if (mapped != MAP_FAILED) return FileText(mapped, size);
    } else {
      ::close(fd);
    }
  }
  Result<std::string> text = read_file_text(path);
  if (!text) return text.error();
  return FileText(std::move(text).value());
}

Result<void> write_file(const std::filesystem::path& path, std::string_view bytes) {
  return write_file(path, std::vector<std::string_view>{bytes});
}

Result<void> write_file(const std::filesystem::path& path,
                        const std::vector<std::string_view>& pieces) {
  return write_file(path, [&](const ByteSink& sink) {
    for (std::string_view bytes : pieces) {
      if (!sink(bytes)) return false;
    }
    return true;
  });
}

Result<void> write_file(const std::filesystem::path& path,
                        const std::function<bool(const ByteSink&)>& produce) {
  const std::string name = path.string();
  const std::string partial = name + ".partial";
  {
    errno = 0;
    FilePtr file(std::fopen(partial.c_str(), "wb"));
    if (!file) {
      return io_error(name, "cannot open " + partial + " for writing: " + errno_text(errno));
    }
    int write_errno = 0;
    const ByteSink sink = [&](std::string_view bytes) {
      if (std::fwrite(bytes.data(), 1, bytes.size(), file.get()) == bytes.size()) return true;
      write_errno = errno;
      return false;
    };
    const bool complete = produce(sink);
    if (write_errno == 0) write_errno = errno;
    const bool flushed = std::fflush(file.get()) == 0;
    const int close_result = std::fclose(file.release());
    if (!complete || !flushed || close_result != 0) {
      std::remove(partial.c_str());
      return io_error(name, "write failed: " + errno_text(write_errno != 0 ? write_errno : errno));
    }
  }
  std::error_code ec;
  std::filesystem::rename(partial, path, ec);
  if (ec) {
    std::remove(partial.c_str());
    return io_error(name, "cannot move " + partial + " into place: " + ec.message());
  }
  return {};
}

}  // namespace markerfill::formats::detail
