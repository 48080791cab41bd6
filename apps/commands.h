#pragma once

/// The `toch` subcommands. Each registers itself on the top-level app with its options and a
/// callback; the callback throws `std::exception` on failure and `main` reports it.

#include <CLI/CLI.hpp>

namespace toch::app {

void RegisterBenchCommand(CLI::App& app);
void RegisterHandCommand(CLI::App& app);
void RegisterKeygenCommand(CLI::App& app);
void RegisterFieldCommand(CLI::App& app);
void RegisterMetricsCommand(CLI::App& app);
void RegisterRecordCommand(CLI::App& app);
void RegisterRefineCommand(CLI::App& app);
void RegisterReplayCommand(CLI::App& app);
void RegisterDemoCommand(CLI::App& app);
void RegisterSynthCommand(CLI::App& app);
void RegisterTrainCommand(CLI::App& app);
void RegisterRefineOfflineCommand(CLI::App& app);
void RegisterTransferCommand(CLI::App& app);
void RegisterEvalCommand(CLI::App& app);

}  // namespace toch::app
