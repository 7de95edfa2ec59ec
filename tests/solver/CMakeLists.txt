keylift_add_test(camera_test.cc LINK keylift::solver)
