# palletdock::proto: the wire messages (protoc-generated from palletdock/v1/*.proto)
# and the codec between them and the model's types, with boundary validation.
find_package(Protobuf REQUIRED)

file(GLOB proto_files CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/palletdock/v1/*.proto)
set(proto_out ${CMAKE_CURRENT_BINARY_DIR}/generated)
file(MAKE_DIRECTORY ${proto_out})
set(generated_sources)
foreach(p ${proto_files})
  get_filename_component(stem ${p} NAME_WE)
  set(cc ${proto_out}/palletdock/v1/${stem}.pb.cc)
  set(h ${proto_out}/palletdock/v1/${stem}.pb.h)
  add_custom_command(
    OUTPUT ${cc} ${h}
    COMMAND protobuf::protoc --proto_path=${CMAKE_CURRENT_SOURCE_DIR} --cpp_out=${proto_out} ${p}
    DEPENDS ${p} protobuf::protoc
    COMMENT "protoc ${stem}.proto"
    VERBATIM)
  list(APPEND generated_sources ${cc})
endforeach()

file(GLOB_RECURSE codec_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(palletdock_proto STATIC ${generated_sources} ${codec_sources})
add_library(palletdock::proto ALIAS palletdock_proto)
# Generated code is included as "palletdock/v1/messages.pb.h"; as a system include
# so that its code does not trip -Wpedantic.
target_include_directories(palletdock_proto SYSTEM PUBLIC ${proto_out})
target_include_directories(palletdock_proto PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(palletdock_proto PUBLIC palletdock::model protobuf::libprotobuf)
set_target_properties(palletdock_proto PROPERTIES POSITION_INDEPENDENT_CODE ON)
set_property(GLOBAL APPEND PROPERTY PALLETDOCK_MODULES palletdock::proto)
