find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs)
palletdock_library(sim DEPS palletdock::model opencv_core opencv_imgproc opencv_imgcodecs)
