# keylift::cad — CAD templates, mesh loading (assimp, PRIVATE), geometric
# classes and the z-buffer rasteriser. See DESIGN.md §1.
find_package(Threads REQUIRED)
keylift_add_library(NAME cad
  SOURCES rasteriser.cc
  PUBLIC_LINK keylift::solver
  PRIVATE_LINK Threads::Threads)
