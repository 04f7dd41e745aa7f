#include "view_runs.hpp"

#include <algorithm>

namespace markerfill::clients {

std::uint32_t ViewRunTracker::observe(const std::string& stream, std::uint64_t session_id,
                                      std::uint32_t metadata_version) {
  Run& run = runs_[stream];
  const bool other_session = run.seen && session_id != run.session_id;
  if (run.ended && (other_session || metadata_version > run.newest_version)) {
    ++run.number;
    run.ended = false;
  }
  if (run.ended) return run.number;  // a late message of the run that ended
  if (!run.seen || other_session) {
    run.seen = true;
    run.session_id = session_id;
    run.newest_version = metadata_version;
  } else {
    run.newest_version = std::max(run.newest_version, metadata_version);
  }
  return run.number;
}

std::uint32_t ViewRunTracker::end(const std::string& stream) {
  Run& run = runs_[stream];
  run.ended = true;
  return run.number;
}

std::uint32_t ViewRunTracker::current(const std::string& stream) const {
  const auto run = runs_.find(stream);
  return run == runs_.end() ? 0 : run->second.number;
}

}  // namespace markerfill::clients
