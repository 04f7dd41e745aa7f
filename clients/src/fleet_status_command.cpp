#include "fleet_status_command.hpp"

#include <algorithm>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <vector>

#include "markerfill/redis/fleet.hpp"
#include "markerfill/redis/redis_client.hpp"

namespace markerfill::clients {

CLI::App* add_fleet_status_command(CLI::App& app, FleetStatusArgs& args) {
  CLI::App* status = app.add_subcommand(
      "status", "Print a markerfilld fleet on Redis: workers, streams owned, lag behind input.");
  status->add_option("--redis", args.redis, "The fleet's Redis, redis://HOST:PORT")->required();
  status->add_flag("--json", args.json, "Print the workers' status objects as a JSON array");
  return status;
}

int run_fleet_status_command(const FleetStatusArgs& args) {
  const char* const me = "markerfill status";
  Expected<redis::RedisEndpoint, Error> endpoint = redis::parse_redis_url(args.redis);
  if (!endpoint) {
    std::fprintf(stderr, "%s: %s\n", me, endpoint.error().message.c_str());
    return 2;
  }
  Expected<redis::RedisClient, redis::RedisError> client =
      redis::RedisClient::connect(*endpoint, 1000, 2000);
  if (!client) {
    std::fprintf(stderr, "%s: %s\n", me, client.error().message.c_str());
    return 1;
  }
  std::vector<std::string> keys;
  std::string cursor = "0";
  do {
    Expected<redis::Reply, redis::RedisError> scan =
        client->command({"SCAN", cursor, "MATCH", redis::status_key("*"), "COUNT", "1000"});
    if (!scan) {
      std::fprintf(stderr, "%s: %s\n", me, scan.error().message.c_str());
      return 1;
    }
    if (scan->elements.size() != 2) break;
    cursor = scan->elements[0].text;
    for (const redis::Reply& key : scan->elements[1].elements) keys.push_back(key.text);
  } while (cursor != "0");
  std::sort(keys.begin(), keys.end());
  nlohmann::json workers = nlohmann::json::array();
  for (const std::string& key : keys) {
    Expected<redis::Reply, redis::RedisError> value = client->command({"GET", key});
    if (!value) {
      std::fprintf(stderr, "%s: %s\n", me, value.error().message.c_str());
      return 1;
    }
    if (value->type != redis::Reply::Type::string) continue;  // expired meanwhile
    nlohmann::json parsed = nlohmann::json::parse(value->text, nullptr, false);
    if (!parsed.is_discarded() && parsed.is_object()) workers.push_back(std::move(parsed));
  }
  Expected<redis::Reply, redis::RedisError> streams =
      client->command({"SCARD", redis::streams_key});
  if (args.json) {
    std::printf("%s\n", workers.dump(1).c_str());
    return 0;
  }
  std::printf("fleet at %s: %zu workers, %lld streams\n", args.redis.c_str(), workers.size(),
              static_cast<long long>(streams ? streams->integer : 0));
  for (const nlohmann::json& w : workers) {
    const nlohmann::json& c = w.value("counters", nlohmann::json::object());
    const nlohmann::json& owned = w.value("streams", nlohmann::json::object());
    std::printf(
        "worker %s  redis %s  streams %zu  takeovers %llu  handovers %llu  "
        "duplicates refused %llu  redis losses %llu\n",
        w.value("worker", std::string("?")).c_str(), w.value("redis", std::string("?")).c_str(),
        owned.size(), c.value("takeovers", 0ULL), c.value("handovers", 0ULL),
        c.value("duplicates_refused", 0ULL), c.value("redis_losses", 0ULL));
    for (const auto& [name, s] : owned.items()) {
      std::printf("  stream %s  last input %s  lag %llu ms  frames in %llu%s%s\n", name.c_str(),
                  s.value("last_input_id", std::string("?")).c_str(), s.value("lag_ms", 0ULL),
                  s.value("frames_in", 0ULL), s.value("catching_up", false) ? "  catching up" : "",
                  s.value("ended", false) ? "  ended" : "");
    }
  }
  return 0;
}

}  // namespace markerfill::clients
