palletdock_tests_in_folder(LIBS palletdock::planner palletdock::estimator)
