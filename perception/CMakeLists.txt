find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc ximgproc imgcodecs)
find_package(Ceres REQUIRED)
palletdock_library(perception DEPS palletdock::model opencv_core opencv_imgproc Ceres::ceres
                   PRIVATE_DEPS opencv_ximgproc)
