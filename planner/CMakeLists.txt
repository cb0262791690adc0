find_package(NLopt REQUIRED)
palletdock_library(planner DEPS palletdock::model NLopt::nlopt)
