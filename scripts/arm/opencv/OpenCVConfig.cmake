# The OpenCV modules of the armhf sysroot (scripts/arm/sysroot.sh), for the cross build only:
# Debian's own config comes with libopencv-dev, which needs every module installed.
set(OpenCV_VERSION 4.6.0)
set(OpenCV_INCLUDE_DIRS ${CMAKE_SYSROOT}/usr/include/opencv4)
set(OpenCV_LIBS)
foreach(module core imgproc imgcodecs calib3d features2d flann)
  add_library(opencv_${module} SHARED IMPORTED)
  set_target_properties(opencv_${module} PROPERTIES
    IMPORTED_LOCATION ${CMAKE_SYSROOT}/usr/lib/arm-linux-gnueabihf/libopencv_${module}.so
    INTERFACE_INCLUDE_DIRECTORIES ${OpenCV_INCLUDE_DIRS})
  list(APPEND OpenCV_LIBS opencv_${module})
endforeach()
set(OpenCV_FOUND TRUE)
