# keylift::cad — CAD templates, mesh loading (assimp, PRIVATE), geometric
# classes and the z-buffer rasteriser. See DESIGN.md §1.
find_package(Threads REQUIRED)
find_package(assimp REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
keylift_add_library(NAME cad
  SOURCES rasteriser.cc car_generator.cc mesh_io.cc template_library.cc
    occluder_meshes.cc
  PUBLIC_HEADERS car_generator.h mesh_io.h occluder_meshes.h rasteriser.h template_library.h
  PUBLIC_LINK keylift::solver
  PRIVATE_LINK keylift::util assimp::assimp $<BUILD_INTERFACE:nlohmann_json::nlohmann_json> Threads::Threads)
# Default templates.json location (KEYLIFT_TEMPLATES overrides it at run time).
target_compile_definitions(keylift_cad PRIVATE KEYLIFT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# The templates travel with an installed keylift: DefaultTemplatesPath()
# falls back to them when the source tree is gone.
target_compile_definitions(keylift_cad PRIVATE
  KEYLIFT_INSTALLED_TEMPLATES="${CMAKE_INSTALL_FULL_DATADIR}/keylift/cad_models/templates.json")
install(FILES templates.json DESTINATION ${CMAKE_INSTALL_DATADIR}/keylift/cad_models)
install(DIRECTORY templates DESTINATION ${CMAKE_INSTALL_DATADIR}/keylift/cad_models)
