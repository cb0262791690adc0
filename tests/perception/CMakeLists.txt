# Tests on synthetic features and images; those on rendered frames also link the simulator.
palletdock_test(front_fit LIBS palletdock::perception)
palletdock_test(radon LIBS palletdock::perception)
palletdock_test(peak_estimator LIBS palletdock::perception)
palletdock_test(rendered_frames LIBS palletdock::perception palletdock::sim palletdock::mission)
