# keylift::util — the plumbing every other module shares: the thread pool
# (parallel.h), whole-file reads and atomic writes (file_io.h) and JSON reading
# with its checks (json_file.h) and order statistics (statistics.h). It depends on nothing of keylift, so that
# solver/, cad_models/ and kitti/ can all link it; built in KEYLIFT_SOLVER_ONLY
# too, because keylift::solver's batch API runs on ParallelFor.
find_package(Threads REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
keylift_add_library(NAME util
  SOURCES file_io.cc json_file.cc statistics.cc
  PUBLIC_HEADERS file_io.h json_file.h parallel.h statistics.h
  # parallel.h starts std::threads; json_file.h includes nlohmann/json.hpp,
  # header-only, passed on in the build tree only (see json_file.h).
  PUBLIC_LINK Threads::Threads $<BUILD_INTERFACE:nlohmann_json::nlohmann_json>)
