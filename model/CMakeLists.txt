palletdock_library(model DEPS Eigen3::Eigen nlohmann_json::nlohmann_json)
