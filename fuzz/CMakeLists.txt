# A separate, small CMake project for the libFuzzer harness, so that the main g++
# build never depends on clang. It compiles the model, the generated messages and the
# codec with clang and -fsanitize=fuzzer-no-link,address,undefined, then links
#   decode_fuzzer  (-fsanitize=fuzzer,address,undefined)  and
#   seed_corpus    (writes the seed inputs of fuzz/corpus/).
# Build and run: scripts/fuzz-briefly [SECONDS]   (docs/protocol.md, "Fuzzing").
cmake_minimum_required(VERSION 3.25)
project(palletdock_fuzz LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "fuzz/: configure with CXX=clang++ (libFuzzer is part of clang)")
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nlohmann_json 3 REQUIRED)
find_package(Protobuf REQUIRED)

get_filename_component(root ${CMAKE_CURRENT_SOURCE_DIR}/.. ABSOLUTE)
set(proto_out ${CMAKE_CURRENT_BINARY_DIR}/generated)
file(MAKE_DIRECTORY ${proto_out})
file(GLOB proto_files ${root}/proto/palletdock/v1/*.proto)
set(generated)
foreach(p ${proto_files})
  get_filename_component(stem ${p} NAME_WE)
  add_custom_command(
    OUTPUT ${proto_out}/palletdock/v1/${stem}.pb.cc ${proto_out}/palletdock/v1/${stem}.pb.h
    COMMAND protobuf::protoc --proto_path=${root}/proto --cpp_out=${proto_out} ${p}
    DEPENDS ${p} VERBATIM)
  list(APPEND generated ${proto_out}/palletdock/v1/${stem}.pb.cc)
endforeach()

file(GLOB model_sources ${root}/model/src/*.cpp)
file(GLOB codec_sources ${root}/proto/src/*.cpp)
add_library(fuzz_codec OBJECT ${model_sources} ${generated} ${codec_sources})
target_include_directories(fuzz_codec PUBLIC ${root}/model/include ${root}/proto/include ${proto_out})
target_link_libraries(fuzz_codec PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json protobuf::libprotobuf)
target_compile_options(fuzz_codec PUBLIC -g -O1 -fno-omit-frame-pointer
                       -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined)

add_executable(decode_fuzzer decode_fuzzer.cpp)
target_link_libraries(decode_fuzzer PRIVATE fuzz_codec)
target_link_options(decode_fuzzer PRIVATE -fsanitize=fuzzer,address,undefined)

add_executable(seed_corpus seed_corpus.cpp)
target_link_libraries(seed_corpus PRIVATE fuzz_codec)
target_link_options(seed_corpus PRIVATE -fsanitize=address,undefined)
