// palletdock keygen: writes a CURVE key pair for a node or client (docs/protocol.md,
// "Security"): PREFIX.key (secret, mode 0600) and PREFIX.pub (public), Z85 text.
#include <cstdio>
#include <filesystem>

#include "command_registry.h"
#include "palletdock/nodes/security.h"

namespace palletdock::apps {
namespace {

struct Options {
  std::string out{};
  bool force{false};
};

int Run(const Options& o) {
  for (const char* ext : {".key", ".pub"})
    if (!o.force && std::filesystem::exists(o.out + ext)) {
      std::fprintf(stderr, "palletdock keygen: %s%s exists (use --force to overwrite)\n", o.out.c_str(), ext);
      return 1;
    }
  const nodes::CurveKeyPair pair = nodes::CurveKeyPair::Generate();
  nodes::WriteKeyPair(pair, o.out);
  std::printf("wrote %s.key (secret, 0600) and %s.pub (public %s)\n", o.out.c_str(), o.out.c_str(),
              pair.public_z85.c_str());
  return 0;
}

const CommandRegistration kRegistration("keygen", [](CLI::App& app, int* exit_code) {
  auto opts = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand("keygen", "write a CURVE key pair: PREFIX.key (secret) and PREFIX.pub");
  cmd->add_option("--out", opts->out, "file prefix")->required();
  cmd->add_flag("--force", opts->force, "overwrite existing files");
  cmd->callback([opts, exit_code] { *exit_code = Run(*opts); });
});

}  // namespace
}  // namespace palletdock::apps
