# A pose pipeline of someone else's that links keylift's solver only: no torch,
# no OpenCV, no assimp. Built by .ci/run against an installed keylift.
cmake_minimum_required(VERSION 3.16)
project(solver_consumer LANGUAGES CXX)
find_package(keylift 0.1 REQUIRED COMPONENTS solver)
add_executable(solver_consumer main.cc)
target_link_libraries(solver_consumer PRIVATE keylift::solver)
