# keylift_add_library(NAME <module> SOURCES ... PUBLIC_HEADERS ...
#                     [PUBLIC_LINK ...] [PRIVATE_LINK ...])
#   Builds keylift_<module>, aliases it keylift::<module>, installs and exports it
#   into the keylift-<module> export set, and installs the headers named in
#   PUBLIC_HEADERS (paths relative to the module folder, kept: internal/x.h
#   installs as keylift/<folder>/internal/x.h). Headers not listed are
#   implementation detail and are not installed.
function(keylift_add_library)
  cmake_parse_arguments(ARG "" "NAME" "SOURCES;PUBLIC_HEADERS;PUBLIC_LINK;PRIVATE_LINK" ${ARGN})
  if(NOT ARG_PUBLIC_HEADERS)
    message(FATAL_ERROR "keylift_add_library(${ARG_NAME}): PUBLIC_HEADERS is empty")
  endif()
  set(target keylift_${ARG_NAME})
  add_library(${target} ${ARG_SOURCES})
  add_library(keylift::${ARG_NAME} ALIAS ${target})
  set_target_properties(${target} PROPERTIES EXPORT_NAME ${ARG_NAME})
  target_compile_features(${target} PUBLIC cxx_std_17)
  target_include_directories(${target} PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/keylift>)
  target_link_libraries(${target} PUBLIC ${ARG_PUBLIC_LINK} PRIVATE ${ARG_PRIVATE_LINK})
  target_compile_options(${target} PRIVATE -Wall -Wextra)
  install(TARGETS ${target} EXPORT keylift-${ARG_NAME}
    ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
    LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
    RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  install(EXPORT keylift-${ARG_NAME} NAMESPACE keylift::
    DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/keylift)
  # Headers install under their folder name (keylift/cad_models/, not
  # keylift/cad/) because they include each other as "cad_models/x.h".
  get_filename_component(folder ${CMAKE_CURRENT_SOURCE_DIR} NAME)
  foreach(header ${ARG_PUBLIC_HEADERS})
    if(NOT EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${header})
      message(FATAL_ERROR "keylift_add_library(${ARG_NAME}): no header ${header}")
    endif()
    get_filename_component(subdir ${header} DIRECTORY)
    install(FILES ${header} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/keylift/${folder}/${subdir})
  endforeach()
endfunction()

# keylift_add_test(<source.cc> LINK <targets...>)
#   One test executable per test file (COLMAP_ADD_TEST / ceres_test style), named
#   after the file, registered with ctest through gtest_discover_tests.
function(keylift_add_test source)
  cmake_parse_arguments(ARG "" "" "LINK" ${ARGN})
  get_filename_component(name ${source} NAME_WE)
  get_filename_component(dir ${CMAKE_CURRENT_SOURCE_DIR} NAME)
  set(target ${dir}_${name})
  add_executable(${target} ${source})
  target_link_libraries(${target} PRIVATE ${ARG_LINK} GTest::gtest GTest::gtest_main)
  target_compile_options(${target} PRIVATE -Wall -Wextra)
  gtest_discover_tests(${target} DISCOVERY_TIMEOUT 60
    PROPERTIES ENVIRONMENT "KEYLIFT_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
endfunction()
