# palletdock::nodes: the ZeroMQ transport, security, plan service, liveness and
# recording that the module nodes are thin adapters over (docs/protocol.md).
find_package(cppzmq REQUIRED)
palletdock_library(nodes DEPS palletdock::proto palletdock::model cppzmq)
