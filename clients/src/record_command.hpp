#pragma once

#include <CLI/CLI.hpp>
#include <optional>
#include <string>

#include "markerfill/engine/types.hpp"
#include "markerfill/protocol/frame.hpp"
#include "stream_support.hpp"

namespace markerfill::clients {

struct RecordArgs {
  std::string endpoint;  // the daemon's PUB output
  std::string stream;
  std::string output;          // .c3d, .trc or .csv
  std::string topic = "live";  // live | smoothed
  std::optional<long> frames;  // stop after this many frames (default: at end-of-stream)
  long timeout_ms = 10000;     // no frame of the topic for this long is an error
  bool allow_loss = false;     // lost frames (sequence gaps) do not change the exit code
  // Writes the model schedule the daemon's status reported ({"late_swaps", "schedule"}), for
  // `markerfill fill --lag --model-schedule FILE` to reproduce the run.
  std::string schedule_out;
  bool quiet = false;
  CurveClientArgs curve;
};

CLI::App* add_record_command(CLI::App& app, RecordArgs& args);

// Wire state → file state: observed → observed, filled_live / filled_smoothed → filled,
// unfillable → unfillable, missing → missing; input_rejected is filled when it carries an
// estimate and missing otherwise, as is source_filled; unset (never in daemon output) is derived
// from the position.
[[nodiscard]] engine::SampleState sample_state_from_wire(protocol::MarkerState state,
                                                         bool has_position);

// Subscribes to <stream>/ on the endpoint and writes the frames of one topic to a file, with
// the stream's labels and rate from its Metadata, positions in mm, states and sd.
// Frames lost on the way (gaps in the daemon's output sequence) are reported and, unless
// allow_loss, make the exit code 3 (the file is still written). The summary line gives the
// end-to-end latency (capture_time_ns → receipt here, wall clocks of one machine).
// The output is checked at the start: "<output>.recording.csv" is created before connecting and
// every kept frame appended to it as it arrives; a CSV output is that file renamed at the end,
// for other formats it is removed once the output is written (kept, and named, when that fails).
// Exit codes: 0; 1 (timeout, unwritable file, marker set unusable); 2 (usage); 3 (frames lost).
int run_record_command(const RecordArgs& args);

}  // namespace markerfill::clients
