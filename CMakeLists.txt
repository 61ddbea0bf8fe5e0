cmake_minimum_required(VERSION 3.10)
project(ravven_tag CXX C)

# Two ways to build this file:
#  * as a catkin package (make build): core, tools, nodelets, gtests and rostests;
#  * core only (-DRAVVEN_CORE_ONLY=ON, used by `make sanitize`): the ROS-free core, its tools and
#    gtests with plain CMake/CTest, e.g. under AddressSanitizer + UndefinedBehaviorSanitizer.
option(RAVVEN_CORE_ONLY "Build only the ROS-free core, tools and gtests (no catkin)" OFF)
option(RAVVEN_SANITIZE "Build with -fsanitize=address,undefined" OFF)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
add_compile_options(-Wall -Wextra -Wno-unused-parameter)
if(RAVVEN_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined)
  add_compile_definitions(RAVVEN_SANITIZED=1)
endif()
# libFuzzer (clang only, with RAVVEN_CORE_ONLY and RAVVEN_SANITIZE): every library gets the
# coverage instrumentation, and test/fuzz builds one fuzz_<name> per harness (`make fuzz`).
option(RAVVEN_FUZZ "Build the libFuzzer harnesses of test/fuzz (clang)" OFF)
if(RAVVEN_FUZZ)
  add_compile_options(-fsanitize=fuzzer-no-link)
  # The front end's row kernels keep their edge counters but not the comparison hooks: one hook
  # call per compare per pixel was half of a frame's time, and a pixel loop parses nothing.
  set_source_files_properties(src/preprocess.cpp src/gradient.cpp src/kirsch.cpp src/binarize.cpp src/cordic.cpp
                              PROPERTIES COMPILE_OPTIONS -fno-sanitize-coverage=trace-cmp)
endif()

find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs calib3d)
find_package(apriltag REQUIRED)
find_package(Eigen3 REQUIRED)
find_package(yaml-cpp REQUIRED)
# Google Highway (libhwy-dev): the explicit SIMD of the front end's row kernels (simd.h). Its
# headers only: the dispatch is the core's own (src/simd_dispatch.h says why).
find_package(hwy REQUIRED)

set(RAVVEN_CATKIN_COMPONENTS roscpp nodelet pluginlib sensor_msgs geometry_msgs std_msgs
    image_transport cv_bridge tf2 tf2_ros tf2_eigen tf2_geometry_msgs dynamic_reconfigure
    diagnostic_updater message_filters image_geometry visualization_msgs nav_msgs rosbag)
if(NOT RAVVEN_CORE_ONLY)
  find_package(catkin REQUIRED COMPONENTS ${RAVVEN_CATKIN_COMPONENTS} message_generation)
  # msg/*.msg and cfg/*.cfg are globbed: a new message or reconfigure file needs no edit here.
  file(GLOB RAVVEN_MSGS CONFIGURE_DEPENDS RELATIVE ${PROJECT_SOURCE_DIR}/msg ${PROJECT_SOURCE_DIR}/msg/*.msg)
  add_message_files(DIRECTORY msg FILES ${RAVVEN_MSGS})
  generate_messages(DEPENDENCIES std_msgs geometry_msgs)
  file(GLOB RAVVEN_CFGS CONFIGURE_DEPENDS RELATIVE ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/cfg/*.cfg)
  if(RAVVEN_CFGS)
    generate_dynamic_reconfigure_options(${RAVVEN_CFGS})
  endif()
  catkin_package(
    INCLUDE_DIRS include
    LIBRARIES ravven_tag_core ravven_tag_backend ravven_tag_nodelets
    CATKIN_DEPENDS ${RAVVEN_CATKIN_COMPONENTS} message_runtime
  )
  set(RAVVEN_BIN_DIR ${CATKIN_PACKAGE_BIN_DESTINATION})
endif()

# ---- core: ROS-free, OpenCV-free ---------------------------------------------------------------
file(GLOB RAVVEN_CORE_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/*.cpp
     ${PROJECT_SOURCE_DIR}/src/fpga/*.cpp)
add_library(ravven_tag_core ${RAVVEN_CORE_SOURCES})
target_include_directories(ravven_tag_core PUBLIC ${PROJECT_SOURCE_DIR}/include)
# The kernel files re-include themselves once per SIMD target (HWY_TARGET_INCLUDE "src/...").
target_include_directories(ravven_tag_core PRIVATE ${PROJECT_SOURCE_DIR}
                           $<TARGET_PROPERTY:hwy::hwy,INTERFACE_INCLUDE_DIRECTORIES>)
# Highway's SSE4 and AVX2 targets need PCLMUL and AES only for its crypto ops, which no kernel
# uses: without the requirement -march=haswell (which GCC gives no AES) makes AVX2 the static
# target of a one-target build (-DHWY_COMPILE_ONLY_STATIC), and CPUs without AES-NI get SSE4/AVX2.
target_compile_definitions(ravven_tag_core PRIVATE HWY_DISABLE_PCLMUL_AES)
set_target_properties(ravven_tag_core PROPERTIES POSITION_INDEPENDENT_CODE ON)
if(NOT RAVVEN_SANITIZE)
  target_compile_options(ravven_tag_core PRIVATE -O3)
endif()

# ---- back end (stages 6-8: quads, decode, pose): ROS-free; libapriltag for the code books,
# OpenCV for PnP and undistortion, Eigen for the math ------------------------------------------
file(GLOB RAVVEN_BACKEND_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/backend/*.cpp)
add_library(ravven_tag_backend ${RAVVEN_BACKEND_SOURCES} ${PROJECT_SOURCE_DIR}/src/backend/backend_version.c)
target_include_directories(ravven_tag_backend PUBLIC ${PROJECT_SOURCE_DIR}/include ${OpenCV_INCLUDE_DIRS}
                           ${EIGEN3_INCLUDE_DIR})
target_link_libraries(ravven_tag_backend PUBLIC ravven_tag_core ${OpenCV_LIBS} apriltag::apriltag yaml-cpp)
set_target_properties(ravven_tag_backend PROPERTIES POSITION_INDEPENDENT_CODE ON)
if(NOT RAVVEN_SANITIZE)
  target_compile_options(ravven_tag_backend PRIVATE -O3)
endif()

# ---- sim: synthetic scenes from libapriltag code books (tests, demo, benchmarks) ---------------
# (the .c files are one-line version symbols, so each library always has a source)
file(GLOB RAVVEN_SIM_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/sim/*.cpp)
add_library(ravven_tag_sim STATIC ${RAVVEN_SIM_SOURCES} ${PROJECT_SOURCE_DIR}/src/sim/sim_version.c)
target_include_directories(ravven_tag_sim PUBLIC ${PROJECT_SOURCE_DIR}/include ${OpenCV_INCLUDE_DIRS})
target_link_libraries(ravven_tag_sim PUBLIC ravven_tag_backend ${OpenCV_LIBS} apriltag::apriltag)
set_target_properties(ravven_tag_sim PROPERTIES POSITION_INDEPENDENT_CODE ON)

# ---- tools (ROS-free): `rosrun ravven_tag <tool>` ----------------------------------------------
file(GLOB RAVVEN_TOOL_COMMON CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/tools/common/*.cpp)
add_library(ravven_tag_tools STATIC ${RAVVEN_TOOL_COMMON} ${PROJECT_SOURCE_DIR}/src/tools/common/tools_version.c)
target_include_directories(ravven_tag_tools PUBLIC ${PROJECT_SOURCE_DIR}/include
                           ${PROJECT_SOURCE_DIR}/src/tools ${OpenCV_INCLUDE_DIRS})
target_link_libraries(ravven_tag_tools PUBLIC ravven_tag_core ravven_tag_backend ravven_tag_sim ${OpenCV_LIBS})
set_target_properties(ravven_tag_tools PROPERTIES POSITION_INDEPENDENT_CODE ON)
# bench's default photos: the repository's test/data (the GPL-2 ViSP photo only from --visp)
set_source_files_properties(${PROJECT_SOURCE_DIR}/src/tools/common/bench.cpp PROPERTIES
                            COMPILE_DEFINITIONS RAVVEN_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/test/data")

file(GLOB RAVVEN_TOOL_MAINS CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/tools/*_main.cpp)
foreach(main ${RAVVEN_TOOL_MAINS})
  get_filename_component(tool ${main} NAME_WE)
  string(REGEX REPLACE "_main$" "" tool ${tool})
  add_executable(${tool} ${main})
  target_link_libraries(${tool} ravven_tag_tools)
  if(NOT RAVVEN_CORE_ONLY)
    set_target_properties(${tool} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CATKIN_DEVEL_PREFIX}/${CATKIN_PACKAGE_BIN_DESTINATION})
    install(TARGETS ${tool} RUNTIME DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
  endif()
endforeach()

# ---- ROS layer: nodelets/ and ros_tools/ (the only C++ that includes ros/) ----------------------
# nodelets/*.cpp and nodelets/common/*.cpp -> libravven_tag_nodelets (the plugins of
# nodelet_plugins.xml and what they share). ros_tools/*_main.cpp -> the programs that need ROS
# (bag_bench, make_flight_bag, fpga_emulator, localize_bench, calibrate_bundle, soak), on
# ros_tools/*.cpp -> libravven_tag_ros_tools (flight bag, benchmarks, soak), which the plugin
# library does not link.
if(NOT RAVVEN_CORE_ONLY)
  file(GLOB RAVVEN_NODELET_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/nodelets/*.cpp
       ${PROJECT_SOURCE_DIR}/nodelets/common/*.cpp)
  add_library(ravven_tag_nodelets ${RAVVEN_NODELET_SOURCES})
  target_include_directories(ravven_tag_nodelets PUBLIC ${PROJECT_SOURCE_DIR}/include ${PROJECT_SOURCE_DIR}/nodelets
                             ${catkin_INCLUDE_DIRS} ${OpenCV_INCLUDE_DIRS} ${EIGEN3_INCLUDE_DIR})
  target_link_libraries(ravven_tag_nodelets PUBLIC ravven_tag_tools ravven_tag_backend ravven_tag_core
                        ${catkin_LIBRARIES} ${OpenCV_LIBS})
  add_dependencies(ravven_tag_nodelets ${PROJECT_NAME}_generate_messages_cpp ${catkin_EXPORTED_TARGETS})
  if(RAVVEN_CFGS)
    add_dependencies(ravven_tag_nodelets ${PROJECT_NAME}_gencfg)
  endif()
  target_compile_options(ravven_tag_nodelets PRIVATE -O2)

  file(GLOB RAVVEN_ROS_TOOL_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/ros_tools/*.cpp)
  file(GLOB RAVVEN_ROS_MAINS CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/ros_tools/*_main.cpp)
  list(REMOVE_ITEM RAVVEN_ROS_TOOL_SOURCES ${RAVVEN_ROS_MAINS})
  add_library(ravven_tag_ros_tools STATIC ${RAVVEN_ROS_TOOL_SOURCES})
  # headers as "ros_tools/<name>.h"
  target_include_directories(ravven_tag_ros_tools PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(ravven_tag_ros_tools PUBLIC ravven_tag_nodelets ravven_tag_sim)
  set_target_properties(ravven_tag_ros_tools PROPERTIES POSITION_INDEPENDENT_CODE ON)
  target_compile_options(ravven_tag_ros_tools PRIVATE -O2)
  foreach(main ${RAVVEN_ROS_MAINS})
    get_filename_component(tool ${main} NAME_WE)
    string(REGEX REPLACE "_main$" "" tool ${tool})
    add_executable(${tool} ${main})
    target_link_libraries(${tool} ravven_tag_ros_tools)
    set_target_properties(${tool} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CATKIN_DEVEL_PREFIX}/${CATKIN_PACKAGE_BIN_DESTINATION})
    install(TARGETS ${tool} RUNTIME DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
  endforeach()
  # fpga_emulator --rtl: the Verilated hw/rtl top behind the device file, when verilator is there
  find_program(RAVVEN_VERILATOR verilator)
  if(RAVVEN_VERILATOR)
    include(${PROJECT_SOURCE_DIR}/hw/sim/rtl_model.cmake)
  endif()
  install(TARGETS ravven_tag_nodelets LIBRARY DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION})
  install(FILES nodelet_plugins.xml DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
  install(DIRECTORY launch cfg DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
  # pipeline.launch runs its manager through it ($(find ravven_tag)/scripts/realtime_exec).
  install(PROGRAMS scripts/realtime_exec DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION}/scripts)
endif()

# ---- tests -------------------------------------------------------------------------------------
# Every test/test_*.cpp is one gtest binary. They read the test data of the repository through
# RAVVEN_SOURCE_DIR (test/data/), and the optional GPL-2 ViSP photo through RAVVEN_SHARED_DIR
# (../shared/peer-data beside the repository), skipping with a message when it is absent.
# (catkin sees the package through links in .ws/src/ravven_tag: resolve one to find ../shared)
get_filename_component(RAVVEN_REAL_CMAKELISTS ${PROJECT_SOURCE_DIR}/CMakeLists.txt REALPATH)
get_filename_component(RAVVEN_REAL_SOURCE_DIR ${RAVVEN_REAL_CMAKELISTS} DIRECTORY)
get_filename_component(RAVVEN_SHARED_DIR ${RAVVEN_REAL_SOURCE_DIR}/../shared ABSOLUTE)
file(GLOB RAVVEN_TESTS CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/test/test_*.cpp)
file(GLOB RAVVEN_TEST_SUPPORT CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/test/support/*.cpp)

if(RAVVEN_CORE_ONLY)
  enable_testing()
  find_package(GTest REQUIRED)
  foreach(t ${RAVVEN_TESTS})
    get_filename_component(name ${t} NAME_WE)
    add_executable(${name} ${t} ${RAVVEN_TEST_SUPPORT})
    target_link_libraries(${name} ravven_tag_tools GTest::gtest GTest::gtest_main pthread)
    target_compile_definitions(${name} PRIVATE RAVVEN_SHARED_DIR="${RAVVEN_SHARED_DIR}" RAVVEN_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
    target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/test)
    add_test(NAME ${name} COMMAND ${name})
  endforeach()
  # The fuzz harnesses: fuzz_replay_<name> (every compiler: the seed corpora and regressions as a
  # CTest test) and, with RAVVEN_FUZZ, the libFuzzer binaries fuzz_<name>.
  add_subdirectory(test/fuzz)
elseif(CATKIN_ENABLE_TESTING)
  foreach(t ${RAVVEN_TESTS})
    get_filename_component(name ${t} NAME_WE)
    catkin_add_gtest(${name} ${t} ${RAVVEN_TEST_SUPPORT} TIMEOUT 600)
    target_link_libraries(${name} ravven_tag_tools gtest_main pthread)
    target_compile_definitions(${name} PRIVATE RAVVEN_SHARED_DIR="${RAVVEN_SHARED_DIR}" RAVVEN_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
    target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/test)
  endforeach()
  # rostests: test/ros/<name>.test; a test/ros/<name>.cpp beside it is its gtest node (linked
  # with the nodelets library), otherwise the .test file names its own test nodes (hztest, ...).
  find_package(rostest REQUIRED)
  file(GLOB RAVVEN_ROSTESTS CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/test/ros/*.test)
  foreach(t ${RAVVEN_ROSTESTS})
    get_filename_component(name ${t} NAME_WE)
    if(EXISTS ${PROJECT_SOURCE_DIR}/test/ros/${name}.cpp)
      add_rostest_gtest(rostest_${name} test/ros/${name}.test test/ros/${name}.cpp)
      target_link_libraries(rostest_${name} ravven_tag_ros_tools gtest pthread)
      target_include_directories(rostest_${name} PRIVATE ${PROJECT_SOURCE_DIR}/test)
      target_compile_definitions(rostest_${name} PRIVATE RAVVEN_SHARED_DIR="${RAVVEN_SHARED_DIR}" RAVVEN_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
      add_dependencies(rostest_${name} ${PROJECT_NAME}_generate_messages_cpp)
    else()
      add_rostest(test/ros/${name}.test)
    endif()
  endforeach()
  find_package(roslaunch REQUIRED)
  roslaunch_add_file_check(launch)
endif()

if(NOT RAVVEN_CORE_ONLY)
  install(TARGETS ravven_tag_core ravven_tag_backend ravven_tag_sim
          ARCHIVE DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION}
          LIBRARY DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION})
  install(DIRECTORY include/ravven_tag/ DESTINATION ${CATKIN_PACKAGE_INCLUDE_DESTINATION})
endif()
