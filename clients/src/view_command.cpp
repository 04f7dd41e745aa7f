#include "view_command.hpp"

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <thread>

#include "markerfill/app/trial_units.hpp"
#include "markerfill/formats/trial_io.hpp"
#include "markerfill/protocol/topic.hpp"
#include "stream_support.hpp"
#include "view_server.hpp"
#include "view_subscriber.hpp"
#include "view_wire.hpp"

#ifndef MARKERFILL_WEB_ROOT
#define MARKERFILL_WEB_ROOT ""
#endif

namespace markerfill::clients {
namespace {

// An installed markerfill (bin/markerfill) serves the page from ../share/markerfill/web; a
// build-tree one from the source tree it was built from.
std::filesystem::path default_web_root() {
  std::error_code error;
  const std::filesystem::path self = std::filesystem::read_symlink("/proc/self/exe", error);
  if (!error) {
    const std::filesystem::path installed =
        self.parent_path().parent_path() / "share" / "markerfill" / "web";
    if (std::filesystem::exists(installed / "index.html", error)) return installed;
  }
  return std::filesystem::path(MARKERFILL_WEB_ROOT);
}

}  // namespace

CLI::App* add_view_command(CLI::App& app, ViewArgs& args) {
  CLI::App* view =
      app.add_subcommand("view", "Show a live stream (--from) or a file in 3D in the web browser.");
  view->add_option("file", args.input, "A C3D / TRC / CSV file to inspect (filled or not)");
  view->add_option("--from", args.endpoint, "The daemon's output endpoint, to watch live");
  view->add_option("--stream", args.stream,
                   "Stream to show (default: the one that is sending frames)")
      ->check(stream_name_check());
  view->add_option("--topic", args.topic, "live (causal filter) or smoothed (fixed-lag)")
      ->capture_default_str()
      ->check(CLI::IsMember({"live", "smoothed"}));
  view->add_option("--http", args.http, "Address:port the page is served on (port 0: any)")
      ->capture_default_str();
  view->add_option("--web-root", args.web_root,
                   "Folder with index.html and node_modules/three (default: share/markerfill/web "
                   "next to an installed markerfill, else the source tree's clients/web)");
  view->add_option("--units", args.units, "Length unit of files that state none (CSV)");
  view->add_option("--max-rate", args.max_rate_hz, "Frames per second sent to the browser")
      ->capture_default_str()
      ->check(CLI::Range(1.0, 60.0));
  add_curve_options(*view, args.curve);
  return view;
}

int run_view_command(const ViewArgs& args) {
  const char* const me = "markerfill view";
  if (args.input.empty() == args.endpoint.empty()) {
    std::fprintf(stderr, "%s: give either a FILE or --from ENDPOINT\n", me);
    return 2;
  }
  const std::size_t colon = args.http.rfind(':');
  long port = -1;
  if (colon != std::string::npos) {
    try {
      std::size_t used = 0;
      port = std::stol(args.http.substr(colon + 1), &used);
      if (used != args.http.size() - colon - 1) port = -1;
    } catch (const std::exception&) {
      port = -1;
    }
  }
  if (port < 0 || port > 65535) {
    std::fprintf(stderr, "%s: --http '%s' is not ADDRESS:PORT\n", me, args.http.c_str());
    return 2;
  }
  const std::string address = args.http.substr(0, colon);

  const std::filesystem::path web_root =
      args.web_root.empty() ? default_web_root() : std::filesystem::path(args.web_root);
  if (!std::filesystem::exists(web_root / "index.html")) {
    std::fprintf(stderr, "%s: no index.html in web root '%s' (use --web-root)\n", me,
                 web_root.string().c_str());
    return 1;
  }
  if (!std::filesystem::exists(web_root / "node_modules/three/build/three.module.js")) {
    std::fprintf(stderr,
                 "%s: three.js is not installed in '%s' (run scripts/install-deps, or npm ci "
                 "there)\n",
                 me, web_root.string().c_str());
    return 1;
  }

  ViewServer server(web_root);
  nlohmann::json hello = {{"type", "hello"}, {"max_rate_hz", args.max_rate_hz}};
  if (!args.input.empty()) {
    formats::ReadOptions read_options;
    read_options.fallback_units = args.units;
    formats::Result<formats::Trial> trial = formats::read_trial(args.input, read_options);
    if (!trial) {
      std::fprintf(stderr, "%s: %s\n", me, trial.error().message.c_str());
      return 1;
    }
    formats::Result<app::UnitScale> scale = app::unit_scale(*trial, args.input);
    if (!scale) {
      std::fprintf(stderr, "%s: %s\n", me, scale.error().message.c_str());
      return 1;
    }
    if (scale->assumed) {
      std::fprintf(stderr, "%s: %s states no length unit; assuming %s (use --units)\n", me,
                   args.input.c_str(), scale->units.c_str());
    }
    if (trial->states.empty()) trial->states = formats::states_from_residuals(*trial);
    hello["mode"] = "file";
    hello["file"] = std::filesystem::path(args.input).filename().string();
    hello["marker_names"] = trial->labels;
    hello["rate_hz"] = trial->rate_hz;
    hello["units"] = scale->units;
    server.set_initial_binary(encode_view_trial(*trial, scale->mm_per_unit));
  } else {
    hello["mode"] = "live";
    hello["endpoint"] = args.endpoint;
    hello["stream"] = args.stream;
    hello["topic"] = args.topic;
  }
  server.publish_text("hello", hello.dump());

  install_interrupt_handlers();
  if (const auto error = server.start(address, static_cast<std::uint16_t>(port)); !error) {
    std::fprintf(stderr, "%s: %s\n", me, error.error().message.c_str());
    return 1;
  }
  std::printf("%s: serving http://%s:%u/ (%s)\n", me, address.c_str(),
              static_cast<unsigned>(server.port()),
              args.input.empty() ? ("from " + args.endpoint + ", topic " + args.topic).c_str()
                                 : args.input.c_str());
  std::fflush(stdout);

  int exit_code = 0;
  if (args.input.empty()) {
    ViewSubscriber::Options options;
    options.endpoint = args.endpoint;
    options.stream = args.stream;
    options.topic =
        args.topic == "live" ? protocol::TopicKind::live : protocol::TopicKind::smoothed;
    options.max_display_hz = args.max_rate_hz;
    options.curve = args.curve;
    exit_code = ViewSubscriber(server, options).run();
  } else {
    while (!interrupted()) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  server.stop();
  return exit_code;
}

}  // namespace markerfill::clients
