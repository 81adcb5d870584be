// vlaf: the command-line front end. Exit codes: 0 success, 1 runtime error, 2 usage error.
// Logs go to stderr; stdout carries only what a command was asked to print.
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>

#include "cli/commands.h"
#include "util/error.h"
#include "util/malloc_tuning.h"
#include "util/mpi_world.h"

int main(int argc, char** argv) {
  vlaf::TuneMallocForTensors();  // a speed setting only: where it cannot be made, nothing else differs
  auto logger = spdlog::stderr_color_mt("vlaf");
  spdlog::set_default_logger(logger);
  // Under mpirun every rank logs to the same terminal; the rank tells the lines apart.
  const vlaf::World& world = vlaf::World::Get();
  spdlog::set_pattern(world.size() == 1
                          ? "[%H:%M:%S] [%^%l%$] %v"
                          : fmt::format("[%H:%M:%S] [rank {}/{}] [%^%l%$] %v", world.rank(), world.size()));

  CLI::App app{"vlaforget: curate demonstrations and unlearn behaviours from VLA robot policies"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "vlaf 0.1.0");
  bool verbose = false;
  app.add_flag("-v,--verbose", verbose, "Debug logging on stderr");
  app.parse_complete_callback([&] {
    spdlog::set_level(verbose ? spdlog::level::debug : spdlog::level::info);
    // The other commands would run whole on every rank and race on their outputs.
    const CLI::App* index = app.get_subcommand("index");
    const bool shares_work = app.got_subcommand("ingest") || app.got_subcommand("triage") ||
                             (app.got_subcommand("index") && index->got_subcommand("embed"));
    if (world.size() > 1 && !shares_work) {
      throw vlaf::Error(
          fmt::format("under mpirun ({} ranks) only ingest, index embed and triage share their work "
                      "across ranks; run this command as one process",
                      world.size()));
    }
  });
  vlaf::cli::AddIngestCommands(app);
  vlaf::cli::AddStoreCommands(app);
  vlaf::cli::AddSimCommands(app);
  vlaf::cli::AddIndexCommands(app);
  vlaf::cli::AddSplitsCommands(app);
  vlaf::cli::AddPolicyCommands(app);
  vlaf::cli::AddTriageCommands(app);
  vlaf::cli::AddUnlearnCommands(app);
  vlaf::cli::AddAuditCommands(app);
  vlaf::cli::AddRunCommands(app);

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
  } catch (const vlaf::Error& e) {
    spdlog::error("{}", e.what());
    return 1;
  } catch (const std::exception& e) {
    spdlog::error("internal error: {}", e.what());
    return 1;
  }
  return 0;
}
