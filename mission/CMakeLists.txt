find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs)
palletdock_library(mission DEPS palletdock::sim palletdock::perception palletdock::estimator palletdock::planner palletdock::nodes
                   opencv_core opencv_imgproc opencv_imgcodecs)
