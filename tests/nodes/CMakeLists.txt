palletdock_tests_in_folder(LIBS palletdock::nodes)
