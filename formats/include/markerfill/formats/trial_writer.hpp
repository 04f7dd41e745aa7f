#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "markerfill/formats/result.hpp"
#include "markerfill/formats/trial.hpp"
#include "markerfill/formats/trial_io.hpp"

namespace markerfill::formats {

// A trial file written as its frames arrive (a recording), in the format its extension names:
// markerfill CSV (.csv), TRC (.trc), the minimal C3D of write_c3d (.c3d) or QTM TSV (.tsv).
// Each append is on disk (written, not synced) when it returns; nothing but the encoding of
// the current batch is held in memory. The header is written with the counts it can have (TRC
// NumFrames / OrigNumFrames and TSV NO_OF_FRAMES zero-padded to 12 digits; C3D header words 4-5,
// POINT:FRAMES and TRIAL:ACTUAL_END_FIELD in a parameter section sized for any count) and
// rewritten in place with the frames written so far at most every second, after a failed
// write and at finish, so that the file reads as a complete trial of those frames (a crash
// leaves the count of the last rewrite). CSV rows equal encode_csv's, TRC / TSV rows and C3D
// data those of encode_trc / encode_qtm_tsv / encode_c3d; a C3D's observed residuals use the
// step of the layout (write_c3d's when it has no residuals) and saturate at 255 steps.
class TrialWriter {
 public:
  // Creates "<path>.partial" and checks that it takes bytes: a probe byte is written and cut
  // off again; start renames it to `path` (whatever `path` held stays until then, and a writer
  // that never started removes it). A path that exists and is not a regular file is refused
  // (the header is rewritten in place), as is an extension of another format.
  static Result<TrialWriter> create(const std::filesystem::path& path);

  TrialWriter(TrialWriter&& other) noexcept;
  TrialWriter& operator=(TrialWriter&& other) noexcept;
  TrialWriter(const TrialWriter&) = delete;
  TrialWriter& operator=(const TrialWriter&) = delete;
  // Closes the file as it is (counts of the last rewrite); one never started is removed.
  ~TrialWriter();

  // Writes the header of `layout`: its labels, rate, units, first frame (and for CSV whether
  // its frames have states / sd / predictors); its frames are not written. Once, first.
  Result<void> start(const Trial& layout);
  // Writes the frames of `rows` (the layout's columns, rate, units and first_frame). After a
  // failed write the file is cut back to the frames written whole and its counts say so; the
  // error names how many frames the file keeps, and the writer takes nothing more.
  Result<void> append(const Trial& rows);
  // Rewrites the counts when frames were written since they were last: for a caller whose
  // frames pause (the counts then hold every frame written, should the process die).
  Result<void> refresh_counts();
  // The counts rewritten, a C3D padded to its 512-byte block, the file closed.
  Result<void> finish();

  [[nodiscard]] bool started() const { return started_; }
  [[nodiscard]] std::int64_t frames_written() const { return frames_; }
  [[nodiscard]] std::uint64_t bytes_written() const { return committed_; }
  // Bytes held for encoding (capacity): bounded by the largest batch's encoding.
  [[nodiscard]] std::size_t buffer_capacity() const;
  [[nodiscard]] const std::filesystem::path& path() const { return path_; }
  [[nodiscard]] FileFormat format() const { return format_; }

 private:
  TrialWriter(std::filesystem::path path, FileFormat format, int fd);
  Result<void> write_at_end(const char* data, std::size_t size);
  Result<std::string> encode_header(std::int64_t frames) const;
  Result<void> rewrite_header();
  IoError failed(const std::string& what, int error_number);
  void close_file();

  std::filesystem::path path_;
  std::filesystem::path partial_;  // the file until start puts it in place
  FileFormat format_ = FileFormat::csv;
  int fd_ = -1;
  Trial layout_;  // no frames
  bool started_ = false;
  bool broken_ = false;
  std::int64_t frames_ = 0;
  std::int64_t counted_frames_ = 0;  // the frame count the header says
  std::uint64_t committed_ = 0;      // bytes of whole frames and the header on disk
  std::size_t header_bytes_ = 0;
  double residual_step_ = 0.0;
  std::string text_;
  std::vector<std::uint8_t> binary_;
  std::chrono::steady_clock::time_point last_rewrite_{};
};

}  // namespace markerfill::formats
