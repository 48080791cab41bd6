#include <spdlog/spdlog.h>

#include <exception>
#include <iostream>

#include "commands.h"

int main(int argc, char** argv) {
  CLI::App app{"toch-stream: real-time correction of hand-object interaction tracking (TOCH)."};
  app.set_version_flag("--version", std::string("toch ") + TOCH_VERSION);
  app.require_subcommand(1);
  toch::app::RegisterBenchCommand(app);
  toch::app::RegisterDemoCommand(app);
  toch::app::RegisterEvalCommand(app);
  toch::app::RegisterFieldCommand(app);
  toch::app::RegisterHandCommand(app);
  toch::app::RegisterKeygenCommand(app);
  toch::app::RegisterMetricsCommand(app);
  toch::app::RegisterRecordCommand(app);
  toch::app::RegisterRefineCommand(app);
  toch::app::RegisterRefineOfflineCommand(app);
  toch::app::RegisterReplayCommand(app);
  toch::app::RegisterSynthCommand(app);
  toch::app::RegisterTrainCommand(app);
  toch::app::RegisterTransferCommand(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::cerr << "toch: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
