# libFuzzer harnesses for every parser keylift has (fuzz/run.sh builds and runs
# them). Configure the whole tree with clang and
#   -DCMAKE_CXX_FLAGS="-fsanitize=address,undefined,fuzzer-no-link"
# so that the libraries are instrumented; the harnesses link libFuzzer's main.
find_package(nlohmann_json 3 REQUIRED)

function(keylift_add_fuzzer name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LINK" ${ARGN})
  add_executable(${name} ${name}.cc ${ARG_SOURCES})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(${name} PRIVATE ${ARG_LINK})
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  target_compile_definitions(${name} PRIVATE KEYLIFT_FUZZ_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endfunction()

keylift_add_fuzzer(fuzz_label LINK keylift::kitti)
keylift_add_fuzzer(fuzz_calib LINK keylift::kitti)
keylift_add_fuzzer(fuzz_image_sets LINK keylift::kitti)
keylift_add_fuzzer(fuzz_keypoints LINK keylift::kitti)
keylift_add_fuzzer(fuzz_png_header SOURCES ${PROJECT_SOURCE_DIR}/apps/image_header.cc
                   LINK keylift::solver)
keylift_add_fuzzer(fuzz_refine_json SOURCES ${PROJECT_SOURCE_DIR}/apps/object_json.cc
                   LINK keylift::kitti keylift::cad keylift::util nlohmann_json::nlohmann_json)
keylift_add_fuzzer(fuzz_templates_json LINK keylift::cad)
keylift_add_fuzzer(fuzz_mesh LINK keylift::cad)
# The model file: only in a tree configured with the network (fuzz/run.sh does
# that when fuzz_model_file is asked for; libtorch itself is not instrumented).
if(TARGET keylift::network)
  keylift_add_fuzzer(fuzz_model_file LINK keylift::network)
endif()
