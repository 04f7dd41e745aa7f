// StreamBuilder: fillers built on its worker thread, in submission order, signalled on the
// eventfd the daemon polls; retired fillers destroyed there.
#include "markerfill/server/stream_builder.hpp"

#include <gtest/gtest.h>
#include <poll.h>

#include <chrono>
#include <string>
#include <vector>

#include "markerfill/server/config.hpp"

namespace markerfill::server::test {
namespace {

// "s<id>" (not "s" + …: a GCC 12 -Wrestrict false positive)
std::string name_of(std::uint64_t id) {
  std::string name = std::to_string(id);
  name.insert(name.begin(), 's');
  return name;
}

bool readable(int fd, int timeout_ms) {
  pollfd p{fd, POLLIN, 0};
  return ::poll(&p, 1, timeout_ms) == 1 && (p.revents & POLLIN) != 0;
}

TEST(StreamBuilder, BuildsInOrderAndSignalsTheEventFd) {
  StreamBuilder builder;
  ASSERT_GE(builder.event_fd(), 0);
  EXPECT_FALSE(readable(builder.event_fd(), 0));
  const Config config;
  for (std::uint64_t id = 1; id <= 3; ++id) {
    StreamBuilder::Job job;
    job.id = id;
    job.stream = name_of(id);
    job.coordinates = static_cast<Eigen::Index>(3 * (40 + id));
    job.options = stream_options(config, 100.0);
    builder.submit(std::move(job));
  }
  EXPECT_EQ(builder.outstanding(), 3U);  // until taken back
  std::vector<StreamBuilder::Built> done;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (done.size() < 3 && std::chrono::steady_clock::now() < deadline) {
    if (!readable(builder.event_fd(), 100)) continue;
    for (StreamBuilder::Built& built : builder.take_done()) done.push_back(std::move(built));
  }
  ASSERT_EQ(done.size(), 3U);
  EXPECT_EQ(builder.outstanding(), 0U);
  EXPECT_FALSE(readable(builder.event_fd(), 0)) << "take_done clears the eventfd";
  for (std::size_t i = 0; i < done.size(); ++i) {
    EXPECT_EQ(done[i].id, i + 1);
    EXPECT_EQ(done[i].stream, name_of(i + 1));
    ASSERT_NE(done[i].filler, nullptr) << done[i].error;
    EXPECT_TRUE(done[i].error.empty());
    EXPECT_GE(done[i].build_ns, 0);
    // Usable on this thread: one frame in, one live frame out.
    const auto coordinates = static_cast<Eigen::Index>(3 * (41 + i));
    const engine::Vector frame = engine::Vector::Constant(coordinates, 100.0);
    std::vector<engine::StreamFrame> smoothed;
    const engine::StreamFrame live = done[i].filler->push(frame, smoothed);
    EXPECT_EQ(live.positions.size(), coordinates);
    EXPECT_EQ(done[i].filler->frames_pushed(), 1);
  }
  // Destroyed on the worker; the builder's destructor joins it.
  for (StreamBuilder::Built& built : done) builder.retire(std::move(built.filler));
  builder.retire(nullptr);  // nothing to do
}

}  // namespace
}  // namespace markerfill::server::test
