set(  test_support_TESTS)
