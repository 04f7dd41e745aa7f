#pragma once

#include <cstdint>
#include <string>

#include "markerfill/protocol/topic.hpp"
#include "stream_support.hpp"
#include "view_server.hpp"

namespace markerfill::clients {

// The ZeroMQ side of `markerfill view`: subscribes to the daemon, keeps only the newest frame
// of the followed stream and hands it to the ViewServer at most `max_display_hz` times a
// second; Metadata and Status go over as JSON text. It never waits for the browser (the
// server's publish calls only swap a pointer under a mutex).
class ViewSubscriber {
 public:
  struct Options {
    std::string endpoint;
    std::string stream;  // empty: follow the stream that is sending frames
    protocol::TopicKind topic = protocol::TopicKind::smoothed;
    double max_display_hz = 60.0;
    CurveClientArgs curve;
  };

  ViewSubscriber(ViewServer& server, Options options);

  // Runs until SIGINT / SIGTERM. Exit code: 0, or 2 for an endpoint ZeroMQ rejects.
  int run();

 private:
  ViewServer& server_;
  Options options_;
};

}  // namespace markerfill::clients
