# The inference stages on synthetic heads (no network, no model file).
foreach(test stages_test from_heads_test)
  keylift_add_test(${test}.cc LINK keylift::inference)
  target_include_directories(inference_${test} PRIVATE ${PROJECT_SOURCE_DIR}/tests/solver)
endforeach()
