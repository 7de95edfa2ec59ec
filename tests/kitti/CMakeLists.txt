keylift_add_test(label_test.cc LINK keylift::kitti)
keylift_add_test(calib_test.cc LINK keylift::kitti)
keylift_add_test(image_sets_test.cc LINK keylift::kitti)
keylift_add_test(dataset_test.cc LINK keylift::kitti)
