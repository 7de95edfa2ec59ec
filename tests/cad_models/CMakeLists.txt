find_package(nlohmann_json 3 REQUIRED)
keylift_add_test(rasteriser_test.cc LINK keylift::cad)
keylift_add_test(mesh_io_test.cc LINK keylift::cad)
keylift_add_test(template_library_test.cc LINK keylift::cad nlohmann_json::nlohmann_json)
target_compile_definitions(cad_models_template_library_test PRIVATE
  KEYLIFT_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
