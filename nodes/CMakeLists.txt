# palletdock::nodes: the ZeroMQ transport, security, plan service, liveness and
# recording, and the module nodes (perception, estimator, planner, simulated vehicle),
# each a thin adapter over its library (docs/protocol.md).
find_package(cppzmq REQUIRED)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc)
palletdock_library(nodes DEPS palletdock::proto palletdock::model palletdock::sim palletdock::perception
                   palletdock::estimator palletdock::planner cppzmq opencv_core opencv_imgproc)
