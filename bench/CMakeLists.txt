# Benchmarks; see docs/PERFORMANCE.md.
find_package(OpenCV REQUIRED COMPONENTS core calib3d)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)

# solver_bench: Lift / Lift + Refine against cv::solvePnP on KITTI-like cars.
if(TARGET keylift::solver AND TARGET keylift::cad AND TARGET keylift::kitti)
  add_executable(solver_bench solver_bench.cc)
  target_link_libraries(solver_bench PRIVATE
    keylift::solver keylift::cad keylift::kitti ${OpenCV_LIBS} CLI11::CLI11 nlohmann_json::nlohmann_json)
  target_compile_options(solver_bench PRIVATE -Wall -Wextra)
endif()

# eval_bench: KITTI evaluation wall time against frames and threads (needs KEYLIFT_DATA).
if(TARGET keylift::kitti)
  add_executable(eval_bench eval_bench.cc)
  target_link_libraries(eval_bench PRIVATE keylift::kitti CLI11::CLI11 nlohmann_json::nlohmann_json)
  target_compile_options(eval_bench PRIVATE -Wall -Wextra)
endif()

# synth_bench: frames/s of the synthetic dataset generator with 1 and 2 threads.
if(TARGET keylift::synth)
  add_executable(synth_bench synth_bench.cc)
  target_link_libraries(synth_bench PRIVATE keylift::synth CLI11::CLI11 nlohmann_json::nlohmann_json)
  target_compile_options(synth_bench PRIVATE -Wall -Wextra)
endif()

# synth_stats: image and label statistics of a real and a synthetic KITTI root, side by side.
if(TARGET keylift::synth)
  add_executable(synth_stats synth_stats.cc)
  target_link_libraries(synth_stats PRIVATE keylift::synth keylift::util CLI11::CLI11 nlohmann_json::nlohmann_json)
  target_compile_options(synth_stats PRIVATE -Wall -Wextra)
endif()

# synth_visibility: visible fractions and occlusion levels of cars in and behind parked rows.
if(TARGET keylift::synth)
  add_executable(synth_visibility synth_visibility.cc)
  target_link_libraries(synth_visibility PRIVATE keylift::synth CLI11::CLI11)
  target_compile_options(synth_visibility PRIVATE -Wall -Wextra)
endif()

# template_bench: depth bias of the CAD templates on real KITTI poses, and the solver oracle.
if(TARGET keylift::synth AND TARGET keylift::labelling)
  add_executable(template_bench template_bench.cc)
  target_link_libraries(template_bench PRIVATE keylift::synth keylift::labelling keylift::util CLI11::CLI11
    nlohmann_json::nlohmann_json)
  target_compile_options(template_bench PRIVATE -Wall -Wextra)
endif()

# rasteriser_bench: cad::Rasterise (1 and 2 threads) and keypoint labels vs cv::fillConvexPoly.
if(TARGET keylift::cad AND TARGET keylift::kitti)
  find_package(OpenCV REQUIRED COMPONENTS core imgproc)
  add_executable(rasteriser_bench rasteriser_bench.cc)
  target_link_libraries(rasteriser_bench PRIVATE
    keylift::cad keylift::kitti keylift::labelling opencv_core opencv_imgproc CLI11::CLI11 nlohmann_json::nlohmann_json)
  target_compile_options(rasteriser_bench PRIVATE -Wall -Wextra)
endif()

# network_bench: network latency per stage at training and full resolution, training images/s.
if(TARGET keylift::network)
  add_executable(network_bench network_bench.cc)
  target_link_libraries(network_bench PRIVATE keylift::network CLI11::CLI11 nlohmann_json::nlohmann_json)
  target_compile_options(network_bench PRIVATE -Wall -Wextra)
endif()

# detect_bench: keylift detect per stage (decode, network, lifting, refinement, drawing) at full KITTI resolution.
if(TARGET keylift::network AND TARGET keylift_apps)
  find_package(OpenCV REQUIRED COMPONENTS core calib3d imgcodecs)
  add_executable(detect_bench detect_bench.cc)
  target_link_libraries(detect_bench PRIVATE keylift_apps keylift::network keylift::util opencv_calib3d
    opencv_imgcodecs
    CLI11::CLI11 nlohmann_json::nlohmann_json)
  target_compile_options(detect_bench PRIVATE -Wall -Wextra)
endif()
