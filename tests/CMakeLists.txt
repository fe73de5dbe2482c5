# Integration and end-to-end tests.
panconvert_add_test(geometry_exactness_test SRCS geometry_exactness_test.cc
                    LINK_LIBS panconvert_converters)
