palletdock_test(se2 LIBS palletdock::model)
palletdock_test(gaussian LIBS palletdock::model)
palletdock_test(motion LIBS palletdock::model)
palletdock_test(camera LIBS palletdock::model)
palletdock_test(measurement_model LIBS palletdock::model)
palletdock_test(scenario LIBS palletdock::model)
# OMPL (Debian libompl-dev) is the reference Reeds-Shepp implementation for the tests
# and for BM_ReedsSheppOmpl. Its config's OMPL_LIBRARIES also names Boost's development
# symlinks (libboost_serialization.so, ...), which Debian installs only with the Boost
# -dev packages; libompl.so itself records its Boost runtime libraries, so link it alone.
find_package(ompl CONFIG REQUIRED)
find_library(PALLETDOCK_OMPL_LIBRARY NAMES ompl PATHS ${OMPL_LIBRARY_DIR} NO_DEFAULT_PATH REQUIRED)
add_library(palletdock_ompl_reference INTERFACE)
target_include_directories(palletdock_ompl_reference SYSTEM INTERFACE ${OMPL_INCLUDE_DIR})
target_link_libraries(palletdock_ompl_reference INTERFACE ${PALLETDOCK_OMPL_LIBRARY})
palletdock_test(reeds_shepp LIBS palletdock::model palletdock_ompl_reference)
