#pragma once

#include <cstdint>
#include <map>
#include <string>

namespace markerfill::clients {

// Numbers the runs of each stream as `markerfill view` sees them, so the page can tell a late
// frame of a run that has ended from the first frame of the next one (the viewer sends the
// newest frame at most every 1/max-rate s, so the end of stream often reaches the page first).
//
// A run ends with the stream's EndOfStream; the next run starts with the first Metadata or
// frame after it that belongs to another daemon session or to a newer metadata version (the
// daemon starts a new model, and so a new version, for every run).
class ViewRunTracker {
 public:
  // The run a Metadata message or a frame of `stream` belongs to.
  std::uint32_t observe(const std::string& stream, std::uint64_t session_id,
                        std::uint32_t metadata_version);
  // The run the EndOfStream of `stream` ends.
  std::uint32_t end(const std::string& stream);
  // The run of `stream` now (for its Status messages).
  [[nodiscard]] std::uint32_t current(const std::string& stream) const;

 private:
  struct Run {
    std::uint32_t number = 0;
    bool ended = false;
    bool seen = false;
    std::uint64_t session_id = 0;
    std::uint32_t newest_version = 0;
  };
  std::map<std::string, Run> runs_;
};

}  // namespace markerfill::clients
