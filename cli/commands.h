// The `vlaf` subcommands. Each Add* registers one stage's subcommands on `app`; the callbacks
// parse options, call that stage's library and print. No logic lives in cli/.
#pragma once

#include <CLI/CLI.hpp>

namespace vlaf::cli {

void AddStoreCommands(CLI::App& app);
void AddIngestCommands(CLI::App& app);
void AddSimCommands(CLI::App& app);
void AddIndexCommands(CLI::App& app);
void AddSplitsCommands(CLI::App& app);
void AddPolicyCommands(CLI::App& app);
void AddTriageCommands(CLI::App& app);
void AddUnlearnCommands(CLI::App& app);
void AddAuditCommands(CLI::App& app);
void AddRunCommands(CLI::App& app);

}  // namespace vlaf::cli
