# palletdock: one CLI; each apps/commands/*.cpp registers one subcommand.
file(GLOB command_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/commands/*.cpp)
get_property(modules GLOBAL PROPERTY PALLETDOCK_MODULES)
add_executable(palletdock main.cpp command_registry.cpp ${command_sources})
target_include_directories(palletdock PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(palletdock PRIVATE ${modules} CLI11::CLI11 nlohmann_json::nlohmann_json)
