// markerfill: command-line tools for gap filling of optical motion-capture marker data.
//
// Exit codes: 0 success; 1 input/output error (unreadable, corrupt or unwritable file, daemon
// unreachable); 2 usage error (bad flags or option values).
#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>
#include <new>

#include "bridge_natnet_command.hpp"
#include "bridge_osc_command.hpp"
#include "bridge_qtm_command.hpp"
#include "evaluate_command.hpp"
#include "fill_command.hpp"
#include "fleet_status_command.hpp"
#include "info_command.hpp"
#include "keygen_command.hpp"
#include "record_command.hpp"
#include "replay_command.hpp"
#include "serve_qtm_command.hpp"
#include "tail_command.hpp"
#include "view_command.hpp"

namespace {

int run(int argc, char** argv) {
  CLI::App app{
      "markerfill: fill gaps in optical motion-capture marker data "
      "(Burke & Lasenby 2016 low-dimensional Kalman smoothing)"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "markerfill " MARKERFILL_VERSION);

  markerfill::clients::FillArgs fill_args;
  CLI::App* fill = markerfill::clients::add_fill_command(app, fill_args);
  markerfill::clients::InfoArgs info_args;
  CLI::App* info = markerfill::clients::add_info_command(app, info_args);
  markerfill::clients::EvaluateArgs evaluate_args;
  CLI::App* evaluate = markerfill::clients::add_evaluate_command(app, evaluate_args);
  markerfill::clients::ReplayArgs replay_args;
  CLI::App* replay = markerfill::clients::add_replay_command(app, replay_args);
  markerfill::clients::RecordArgs record_args;
  CLI::App* record = markerfill::clients::add_record_command(app, record_args);
  markerfill::clients::TailArgs tail_args;
  CLI::App* tail = markerfill::clients::add_tail_command(app, tail_args);
  markerfill::clients::KeygenArgs keygen_args;
  CLI::App* keygen = markerfill::clients::add_keygen_command(app, keygen_args);
  markerfill::clients::FleetStatusArgs fleet_status_args;
  CLI::App* fleet_status = markerfill::clients::add_fleet_status_command(app, fleet_status_args);
  markerfill::clients::ViewArgs view_args;
  CLI::App* view = markerfill::clients::add_view_command(app, view_args);
  CLI::App* bridge = app.add_subcommand(
      "bridge", "Connect a capture system to markerfilld (NatNet and QTM in, OSC out)");
  bridge->require_subcommand(1);
  markerfill::clients::BridgeNatNetArgs bridge_natnet_args;
  CLI::App* bridge_natnet =
      markerfill::clients::add_bridge_natnet_command(*bridge, bridge_natnet_args);
  markerfill::clients::BridgeOscArgs bridge_osc_args;
  CLI::App* bridge_osc = markerfill::clients::add_bridge_osc_command(*bridge, bridge_osc_args);
  markerfill::clients::BridgeQtmArgs bridge_qtm_args;
  CLI::App* bridge_qtm = markerfill::clients::add_bridge_qtm_command(*bridge, bridge_qtm_args);
  CLI::App* serve = app.add_subcommand(
      "serve", "Serve markerfilld's filled stream to capture-system clients (QTM RT)");
  serve->require_subcommand(1);
  markerfill::clients::ServeQtmArgs serve_qtm_args;
  CLI::App* serve_qtm = markerfill::clients::add_serve_qtm_command(*serve, serve_qtm_args);

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return 2;
  }
  if (fill->parsed()) return markerfill::clients::run_fill_command(fill_args);
  if (info->parsed()) return markerfill::clients::run_info_command(info_args);
  if (evaluate->parsed()) return markerfill::clients::run_evaluate_command(evaluate_args);
  if (replay->parsed()) return markerfill::clients::run_replay_command(replay_args);
  if (record->parsed()) return markerfill::clients::run_record_command(record_args);
  if (tail->parsed()) return markerfill::clients::run_tail_command(tail_args);
  if (keygen->parsed()) return markerfill::clients::run_keygen_command(keygen_args);
  if (fleet_status->parsed()) {
    return markerfill::clients::run_fleet_status_command(fleet_status_args);
  }
  if (view->parsed()) return markerfill::clients::run_view_command(view_args);
  if (bridge_natnet->parsed()) {
    return markerfill::clients::run_bridge_natnet_command(bridge_natnet_args);
  }
  if (bridge_osc->parsed()) return markerfill::clients::run_bridge_osc_command(bridge_osc_args);
  if (bridge_qtm->parsed()) return markerfill::clients::run_bridge_qtm_command(bridge_qtm_args);
  if (serve_qtm->parsed()) return markerfill::clients::run_serve_qtm_command(serve_qtm_args);
  return 2;
}

}  // namespace

// No exception leaves main: out of memory or anything unexpected is one line and exit 1.
int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "markerfill: out of memory (the input is too large for this machine)\n");
  } catch (const std::exception& error) {
    std::fprintf(stderr, "markerfill: internal error: %s\n", error.what());
  } catch (...) {
    std::fprintf(stderr, "markerfill: internal error\n");
  }
  return 1;
}
