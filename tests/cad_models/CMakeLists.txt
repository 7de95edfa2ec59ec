keylift_add_test(rasteriser_test.cc LINK keylift::cad)
