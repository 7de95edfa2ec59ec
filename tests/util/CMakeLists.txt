keylift_add_test(file_io_test.cc LINK keylift::util)
keylift_add_test(parallel_test.cc LINK keylift::util)
keylift_add_test(json_file_test.cc LINK keylift::util)
keylift_add_test(statistics_test.cc LINK keylift::util)
