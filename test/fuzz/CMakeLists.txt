# Fuzz harnesses (test/fuzz/fuzz_<name>.cpp, each one LLVMFuzzerTestOneInput), their seed corpora
# (corpus/<name>/), the inputs of fixed findings (regressions/<name>/) and dictionaries
# (dict/<name>.dict). Included by the core-only build (RAVVEN_CORE_ONLY):
#   fuzz_replay_<name>  the harness with replay_main.cpp (any compiler), also the CTest test
#                  that runs it on the corpus and the regressions (`make sanitize`, under ASan + UBSan);
#   fuzz_<name>    with RAVVEN_FUZZ (clang): the libFuzzer binary that `make fuzz` runs.
file(GLOB RAVVEN_FUZZ_HARNESSES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_*.cpp)
# The harnesses need the core and the back end only (not the sim and tools libraries, which the
# clang build then need not compile); image_load takes the tools' image_io.cpp itself.
set(RAVVEN_FUZZ_IMAGE_IO ${PROJECT_SOURCE_DIR}/src/tools/common/image_io.cpp)
function(ravven_fuzz_target target harness name)
  target_link_libraries(${target} ravven_tag_backend ${OpenCV_LIBS} pthread)
  target_include_directories(${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/src/tools
                             ${OpenCV_INCLUDE_DIRS})
  if(name STREQUAL "image_load")
    target_sources(${target} PRIVATE ${RAVVEN_FUZZ_IMAGE_IO})
  endif()
endfunction()
foreach(h ${RAVVEN_FUZZ_HARNESSES})
  get_filename_component(name ${h} NAME_WE)
  string(REGEX REPLACE "^fuzz_" "" name ${name})
  set(inputs ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
    list(APPEND inputs ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
  endif()
  add_executable(fuzz_replay_${name} ${h} ${CMAKE_CURRENT_SOURCE_DIR}/replay_main.cpp)
  ravven_fuzz_target(fuzz_replay_${name} ${h} ${name})
  add_test(NAME fuzz_replay_${name} COMMAND fuzz_replay_${name} ${inputs})
  if(RAVVEN_FUZZ)
    add_executable(fuzz_${name} ${h})
    ravven_fuzz_target(fuzz_${name} ${h} ${name})
    target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  endif()
endforeach()

# The ROS message conversions (ros/fuzz_ros_conversions.cpp over nodelets/common/ros_conversions.cpp)
# in this ROS-free build too, so that they are fuzzed and replayed under the sanitizers: Debian's
# ROS message headers (sensor_msgs, std_msgs) and the package's own messages generated here with
# gencpp (no catkin). Left out, with a message, where those are not installed.
find_program(RAVVEN_GENCPP gen_cpp.py PATHS /usr/lib/gencpp NO_DEFAULT_PATH)
find_program(RAVVEN_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH)
find_library(RAVVEN_ROSTIME_LIB rostime)
find_library(RAVVEN_ROS_SERIALIZATION_LIB roscpp_serialization)
find_library(RAVVEN_CPP_COMMON_LIB cpp_common)
find_path(RAVVEN_SENSOR_MSGS_INCLUDE sensor_msgs/Image.h)
if(RAVVEN_GENCPP AND RAVVEN_PYTHON3 AND RAVVEN_ROSTIME_LIB AND RAVVEN_ROS_SERIALIZATION_LIB AND RAVVEN_CPP_COMMON_LIB
   AND RAVVEN_SENSOR_MSGS_INCLUDE AND EXISTS /usr/share/gencpp/msg.h.template AND EXISTS /usr/share/std_msgs/msg)
  file(GLOB RAVVEN_MSGS CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/msg/*.msg)
  set(msg_out ${CMAKE_CURRENT_BINARY_DIR}/ros_msgs/ravven_tag)
  set(msg_headers)
  foreach(m ${RAVVEN_MSGS})
    get_filename_component(mname ${m} NAME_WE)
    add_custom_command(OUTPUT ${msg_out}/${mname}.h
      COMMAND ${RAVVEN_PYTHON3} ${RAVVEN_GENCPP} ${m} -Iravven_tag:${PROJECT_SOURCE_DIR}/msg
              -Istd_msgs:/usr/share/std_msgs/msg -Igeometry_msgs:/usr/share/geometry_msgs/msg
              -p ravven_tag -o ${msg_out} -e /usr/share/gencpp
      DEPENDS ${RAVVEN_MSGS} VERBATIM)
    list(APPEND msg_headers ${msg_out}/${mname}.h)
  endforeach()
  add_custom_target(fuzz_ros_msgs DEPENDS ${msg_headers})
  set(h ${CMAKE_CURRENT_SOURCE_DIR}/ros/fuzz_ros_conversions.cpp)
  set(conv ${PROJECT_SOURCE_DIR}/nodelets/common/ros_conversions.cpp)
  set(inputs ${CMAKE_CURRENT_SOURCE_DIR}/corpus/ros_conversions)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/regressions/ros_conversions)
    list(APPEND inputs ${CMAKE_CURRENT_SOURCE_DIR}/regressions/ros_conversions)
  endif()
  set(ros_targets fuzz_replay_ros_conversions)
  add_executable(fuzz_replay_ros_conversions ${h} ${conv} ${CMAKE_CURRENT_SOURCE_DIR}/replay_main.cpp)
  add_test(NAME fuzz_replay_ros_conversions COMMAND fuzz_replay_ros_conversions ${inputs})
  if(RAVVEN_FUZZ)
    add_executable(fuzz_ros_conversions ${h} ${conv})
    target_link_options(fuzz_ros_conversions PRIVATE -fsanitize=fuzzer)
    list(APPEND ros_targets fuzz_ros_conversions)
  endif()
  foreach(t ${ros_targets})
    add_dependencies(${t} fuzz_ros_msgs)
    ravven_fuzz_target(${t} ${h} ros_conversions)
    target_include_directories(${t} PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/ros_msgs ${PROJECT_SOURCE_DIR}/nodelets)
    target_link_libraries(${t} ${RAVVEN_ROSTIME_LIB} ${RAVVEN_ROS_SERIALIZATION_LIB} ${RAVVEN_CPP_COMMON_LIB})
  endforeach()
else()
  message(STATUS "fuzz: ROS message headers or gencpp not found: no fuzz_ros_conversions")
endif()

# The generator of the seed corpora (run by hand: make_seeds test/fuzz/corpus; not a test).
add_executable(make_seeds EXCLUDE_FROM_ALL ${CMAKE_CURRENT_SOURCE_DIR}/make_seeds.cpp)
target_link_libraries(make_seeds ravven_tag_tools pthread)
