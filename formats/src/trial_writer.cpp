#include "markerfill/formats/trial_writer.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <exception>
#include <new>
#include <utility>

#include "c3d_common.hpp"
#include "markerfill/formats/csv.hpp"
#include "text_encoders.hpp"

namespace markerfill::formats {

namespace {

constexpr int kCountDigits = 12;
constexpr auto kRewriteInterval = std::chrono::seconds(1);

std::string errno_text(int error_number) {
  return std::strerror(error_number);
}

// Writes all of `size` bytes at `offset`; the errno of the failure, else 0.
int write_fully(int fd, const char* data, std::size_t size, std::uint64_t offset) {
  while (size > 0) {
    const ssize_t n = ::pwrite(fd, data, size, static_cast<off_t>(offset));
    if (n < 0) {
      if (errno == EINTR) continue;
      return errno;
    }
    if (n == 0) return EIO;
    data += n;
    size -= static_cast<std::size_t>(n);
    offset += static_cast<std::uint64_t>(n);
  }
  return 0;
}

// The layout without frames: what the header and the rows' numbering need.
Trial layout_of(const Trial& trial) {
  Trial layout;
  layout.labels = trial.labels;
  layout.descriptions = trial.descriptions;
  layout.rate_hz = trial.rate_hz;
  layout.units = trial.units;
  layout.first_frame = trial.first_frame;
  layout.residual_step = trial.residual_step;
  layout.trc_origin = trial.trc_origin;
  layout.positions.resize(0, 3 * layout.marker_count());
  return layout;
}

}  // namespace

TrialWriter::TrialWriter(std::filesystem::path path, FileFormat format, int fd)
    : path_(std::move(path)), format_(format), fd_(fd) {}

TrialWriter::TrialWriter(TrialWriter&& other) noexcept
    : path_(std::move(other.path_)),
      partial_(std::exchange(other.partial_, {})),
      format_(other.format_),
      fd_(std::exchange(other.fd_, -1)),
      layout_(std::move(other.layout_)),
      started_(other.started_),
      broken_(other.broken_),
      frames_(other.frames_),
      counted_frames_(other.counted_frames_),
      committed_(other.committed_),
      header_bytes_(other.header_bytes_),
      residual_step_(other.residual_step_),
      text_(std::move(other.text_)),
      binary_(std::move(other.binary_)),
      last_rewrite_(other.last_rewrite_) {}

TrialWriter& TrialWriter::operator=(TrialWriter&& other) noexcept {
  if (this != &other) {
    close_file();
    path_ = std::move(other.path_);
    partial_ = std::exchange(other.partial_, {});
    format_ = other.format_;
    fd_ = std::exchange(other.fd_, -1);
    layout_ = std::move(other.layout_);
    started_ = other.started_;
    broken_ = other.broken_;
    frames_ = other.frames_;
    counted_frames_ = other.counted_frames_;
    committed_ = other.committed_;
    header_bytes_ = other.header_bytes_;
    residual_step_ = other.residual_step_;
    text_ = std::move(other.text_);
    binary_ = std::move(other.binary_);
    last_rewrite_ = other.last_rewrite_;
  }
  return *this;
}

TrialWriter::~TrialWriter() {
  close_file();
}

void TrialWriter::close_file() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  if (!partial_.empty()) {
    // Never started: nothing was recorded, and whatever the output path held stays.
    std::error_code ignored;
    std::filesystem::remove(partial_, ignored);
    partial_.clear();
  }
}

std::size_t TrialWriter::buffer_capacity() const {
  return text_.capacity() + binary_.capacity();
}

Result<TrialWriter> TrialWriter::create(const std::filesystem::path& path) {
  const std::string name = path.string();
  const std::optional<FileFormat> format = format_from_extension(path);
  if (!format || (*format != FileFormat::csv && *format != FileFormat::trc &&
                  *format != FileFormat::c3d && *format != FileFormat::qtm_tsv)) {
    return io_error(name, "cannot be written as frames arrive (use .c3d, .trc, .csv or .tsv)");
  }
  std::error_code ec;
  const std::filesystem::file_status status = std::filesystem::status(path, ec);
  if (!ec && std::filesystem::exists(status)) {
    if (std::filesystem::is_directory(status)) return io_error(name, "is a directory, not a file");
    if (!std::filesystem::is_regular_file(status)) {
      return io_error(name, "is not a regular file (its header is rewritten in place)");
    }
  }
  std::filesystem::path partial = path;
  partial += ".partial";
  const int fd = ::open(partial.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0666);
  if (fd < 0) return io_error(name, "cannot create: " + errno_text(errno));
  TrialWriter writer(path, *format, fd);
  writer.partial_ = std::move(partial);
  // A full disk or a read-only mount shows on the first byte, not on opening.
  if (const int error = write_fully(fd, "\n", 1, 0); error != 0) {
    writer.close_file();
    return io_error(name, "cannot write: " + errno_text(error));
  }
  if (::ftruncate(fd, 0) != 0) {
    const int error = errno;
    writer.close_file();
    return io_error(name, "cannot truncate: " + errno_text(error));
  }
  return writer;
}

Result<std::string> TrialWriter::encode_header(std::int64_t frames) const {
  const std::string name = path_.string();
  switch (format_) {
    case FileFormat::csv:
      return encode_csv_header(layout_, name);
    case FileFormat::trc:
      return detail::encode_trc_header(layout_, path_.filename().string(), name, frames,
                                       kCountDigits);
    case FileFormat::qtm_tsv:
      return detail::encode_qtm_tsv_header(layout_, name, frames, kCountDigits);
    case FileFormat::c3d: {
      Result<std::vector<std::uint8_t>> bytes = detail::encode_c3d_preamble(
          layout_, static_cast<std::uint64_t>(frames), residual_step_, true, name);
      if (!bytes) return bytes.error();
      return std::string(bytes.value().begin(), bytes.value().end());
    }
    default:
      break;
  }
  return io_error(name, "cannot be written as frames arrive");
}

Result<void> TrialWriter::start(const Trial& layout) {
  const std::string name = path_.string();
  if (started_ || fd_ < 0) return io_error(name, "the recording has already started");
  try {
    layout_ = layout_of(layout);
    if (format_ == FileFormat::c3d) {
      residual_step_ = detail::c3d_residual_step(layout_, 0.0);
      if (!(residual_step_ < 1e30))
        return io_error(name, "cannot write C3D: residuals out of range");
    }
    // CSV columns follow from which of states / sd / predictors the layout's frames have.
    Result<std::string> header =
        format_ == FileFormat::csv ? encode_csv_header(layout, name) : encode_header(0);
    if (!header) return header.error();
    header_bytes_ = header.value().size();
    if (Result<void> written = write_at_end(header.value().data(), header.value().size());
        !written) {
      return written;
    }
  } catch (const std::bad_alloc&) {
    return io_error(name, "out of memory while writing the header");
  }
  // The recording has begun: from now on it is the output, under its own name.
  std::error_code ec;
  std::filesystem::rename(partial_, path_, ec);
  if (ec) return io_error(name, "cannot put the recording in place: " + ec.message());
  partial_.clear();
  started_ = true;
  last_rewrite_ = std::chrono::steady_clock::now();
  return {};
}

IoError TrialWriter::failed(const std::string& what, int error_number) {
  broken_ = true;
  // The partial frame goes, the counts follow the frames that are whole.
  const bool cut = ::ftruncate(fd_, static_cast<off_t>(committed_)) == 0;
  const bool counted = cut && (!started_ || format_ == FileFormat::csv || rewrite_header());
  std::string kept = std::to_string(frames_) + " frames written before it are in the file";
  if (!counted) kept += " (its frame count may not say so)";
  return io_error(path_.string(), what + ": " + errno_text(error_number) + "; the " + kept);
}

Result<void> TrialWriter::write_at_end(const char* data, std::size_t size) {
  if (const int error = write_fully(fd_, data, size, committed_); error != 0) {
    return failed("writing failed", error);
  }
  committed_ += size;
  return {};
}

Result<void> TrialWriter::rewrite_header() {
  Result<std::string> header = encode_header(frames_);
  if (!header) return header.error();
  if (header.value().size() != header_bytes_) {
    return io_error(path_.string(), "the frame count no longer fits its header field");
  }
  if (const int error = write_fully(fd_, header.value().data(), header.value().size(), 0);
      error != 0) {
    return io_error(path_.string(), "rewriting the header failed: " + errno_text(error));
  }
  last_rewrite_ = std::chrono::steady_clock::now();
  counted_frames_ = frames_;
  return {};
}

Result<void> TrialWriter::refresh_counts() {
  if (!started_ || broken_ || fd_ < 0 || format_ == FileFormat::csv) return {};
  if (counted_frames_ == frames_) return {};
  if (Result<void> counted = rewrite_header(); !counted) {
    broken_ = true;
    return counted;
  }
  return {};
}

Result<void> TrialWriter::append(const Trial& rows) {
  const std::string name = path_.string();
  if (!started_ || broken_ || fd_ < 0) return io_error(name, "the recording takes no frames");
  if (rows.marker_count() != layout_.marker_count()) {
    return io_error(name, "frames of another marker set than the recording's");
  }
  if (rows.frame_count() == 0) return {};
  try {
    const char* data = nullptr;
    std::size_t size = 0;
    text_.clear();
    binary_.clear();
    switch (format_) {
      case FileFormat::csv:
        encode_csv_rows(rows, frames_, text_);
        break;
      case FileFormat::trc:
        detail::append_trc_rows(rows, frames_, text_);
        break;
      case FileFormat::qtm_tsv:
        detail::append_qtm_tsv_rows(rows, frames_, text_);
        break;
      case FileFormat::c3d:
        if (Result<void> points = detail::append_c3d_points(rows, residual_step_, binary_, name);
            !points) {
          return points;
        }
        break;
      default:
        return io_error(name, "cannot be written as frames arrive");
    }
    if (format_ == FileFormat::c3d) {
      data = reinterpret_cast<const char*>(binary_.data());
      size = binary_.size();
    } else {
      data = text_.data();
      size = text_.size();
    }
    if (Result<void> written = write_at_end(data, size); !written) return written;
  } catch (const std::bad_alloc&) {
    return io_error(name, "out of memory while encoding frames");
  }
  frames_ += rows.frame_count();
  if (format_ != FileFormat::csv &&
      std::chrono::steady_clock::now() - last_rewrite_ >= kRewriteInterval) {
    if (Result<void> counted = rewrite_header(); !counted) {
      broken_ = true;
      return counted;
    }
  }
  return {};
}

Result<void> TrialWriter::finish() {
  const std::string name = path_.string();
  if (broken_ || fd_ < 0) return io_error(name, "the recording was not written whole");
  if (!started_) return io_error(name, "the recording has no header");
  if (format_ == FileFormat::c3d) {
    const std::uint64_t padded =
        (committed_ + detail::kC3dBlockBytes - 1) / detail::kC3dBlockBytes * detail::kC3dBlockBytes;
    const std::string zeros(padded - committed_, '\0');
    if (Result<void> written = write_at_end(zeros.data(), zeros.size()); !written) return written;
  }
  if (format_ != FileFormat::csv) {
    if (Result<void> counted = rewrite_header(); !counted) {
      broken_ = true;
      return counted;
    }
  }
  const int fd = std::exchange(fd_, -1);
  if (::close(fd) != 0) return io_error(name, "closing failed: " + errno_text(errno));
  return {};
}

}  // namespace markerfill::formats
