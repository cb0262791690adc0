# palletdock_library(<module> [DEPS ...]): a module library from <module>/src/*.cpp
# with public headers in <module>/include, aliased palletdock::<module>.
function(palletdock_library module)
  cmake_parse_arguments(ARG "" "" "DEPS;PRIVATE_DEPS" ${ARGN})
  file(GLOB_RECURSE sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
  if(NOT sources)
    message(STATUS "palletdock: module ${module} has no sources yet; skipped")
    return()
  endif()
  add_library(palletdock_${module} STATIC ${sources})
  add_library(palletdock::${module} ALIAS palletdock_${module})
  target_include_directories(palletdock_${module} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
  target_link_libraries(palletdock_${module} PUBLIC ${ARG_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  set_target_properties(palletdock_${module} PROPERTIES POSITION_INDEPENDENT_CODE ON)
  set_property(GLOBAL APPEND PROPERTY PALLETDOCK_MODULES palletdock::${module})
endfunction()

# palletdock_test(<name> LIBS ...): <name>_test.cpp of the current tests/<module>/
# folder as one ctest executable <module>_<name>_test, as Ceres's ceres_test(name) does.
function(palletdock_test name)
  cmake_parse_arguments(ARG "" "" "LIBS" ${ARGN})
  get_filename_component(dir ${CMAKE_CURRENT_SOURCE_DIR} NAME)
  set(target ${dir}_${name})
  add_executable(${target}_test ${CMAKE_CURRENT_SOURCE_DIR}/${name}_test.cpp)
  target_link_libraries(${target}_test PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main)
  set_target_properties(${target}_test PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  target_compile_definitions(${target}_test PRIVATE
    PALLETDOCK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_test(NAME ${target} COMMAND ${target}_test)
endfunction()

# palletdock_tests_in_folder(LIBS ...): every *_test.cpp of the current tests/<module>/
# folder becomes one palletdock_test.
function(palletdock_tests_in_folder)
  cmake_parse_arguments(ARG "" "" "LIBS" ${ARGN})
  file(GLOB tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
  foreach(t ${tests})
    get_filename_component(n ${t} NAME_WE)
    string(REGEX REPLACE "_test$" "" n ${n})
    palletdock_test(${n} LIBS ${ARG_LIBS})
  endforeach()
endfunction()
