keylift_add_test(keypoint_labels_test.cc LINK keylift::labelling)
