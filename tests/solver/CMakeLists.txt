foreach(test camera_test geometry_test residuals_test lifting_test residual_blocks_test pose_refiner_test
    frame_ground_test)
  keylift_add_test(${test}.cc LINK keylift::solver)
endforeach()
