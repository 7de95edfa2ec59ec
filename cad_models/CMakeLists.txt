# keylift::cad — CAD templates, mesh loading (assimp, PRIVATE), geometric
# classes and the z-buffer rasteriser. See DESIGN.md §1.
find_package(Threads REQUIRED)
find_package(assimp REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
keylift_add_library(NAME cad
  SOURCES rasteriser.cc car_generator.cc mesh_io.cc template_library.cc
  PUBLIC_LINK keylift::solver
  PRIVATE_LINK assimp::assimp $<BUILD_INTERFACE:nlohmann_json::nlohmann_json> Threads::Threads)
# Default templates.json location (KEYLIFT_TEMPLATES overrides it at run time).
target_compile_definitions(keylift_cad PRIVATE KEYLIFT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# The headers include each other as "cad_models/x.h": install them under that
# name too (keylift_add_library installs them as keylift/cad/).
file(GLOB cad_headers ${CMAKE_CURRENT_SOURCE_DIR}/*.h)
install(FILES ${cad_headers} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/keylift/cad_models)
