# fpga_emulator --rtl (hw/sim/rtl_device.h): the top of hw/rtl Verilated for the flight camera's
# layout and linked into fpga_emulator. Included by CMakeLists.txt when verilator is found (make
# deps installs it); without it fpga_emulator refuses --rtl with a message.
set(RAVVEN_RTL_WIDTH 752)
set(RAVVEN_RTL_HEIGHT 480)
set(RAVVEN_RTL_BUFFERS 4)
set(RAVVEN_RTL_SEGMENT_CAPACITY 4096)  # the C++ default (kDefaultSegmentCapacity)
# list layout 1: the four regions after the pixel words (docs/stream_format.md section 11)
math(EXPR RAVVEN_RTL_REGION "(2 * (23 * ${RAVVEN_RTL_SEGMENT_CAPACITY} + 27) + 7) / 8 * 8")
math(EXPR RAVVEN_RTL_STRIDE "${RAVVEN_RTL_WIDTH} * 8")
math(EXPR RAVVEN_RTL_BUFFER_BYTES "${RAVVEN_RTL_STRIDE} * ${RAVVEN_RTL_HEIGHT} + 4 * ${RAVVEN_RTL_REGION}")
file(GLOB RAVVEN_RTL_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/hw/rtl/*.v)
set(RAVVEN_RTL_DIR ${CMAKE_CURRENT_BINARY_DIR}/rtl_model)
# the model's archive and Verilator's run-time objects (built by the model's makefile)
set(RAVVEN_RTL_LIBS ${RAVVEN_RTL_DIR}/Vravven_frontend__ALL.a ${RAVVEN_RTL_DIR}/verilated.o
    ${RAVVEN_RTL_DIR}/verilated_threads.o)
find_program(RAVVEN_GNU_MAKE NAMES make gmake REQUIRED)
execute_process(COMMAND ${RAVVEN_VERILATOR} --getenv VERILATOR_ROOT OUTPUT_VARIABLE RAVVEN_VERILATOR_ROOT
                OUTPUT_STRIP_TRAILING_WHITESPACE)
add_custom_command(
  OUTPUT ${RAVVEN_RTL_LIBS}
  COMMAND ${RAVVEN_VERILATOR} --cc --build -j 1 -O3 --x-assign fast --x-initial fast
          -Wno-WIDTH -Wno-UNUSED -Wno-DECLFILENAME --top-module ravven_frontend -Mdir ${RAVVEN_RTL_DIR}
          -GWIDTH=${RAVVEN_RTL_WIDTH} -GHEIGHT=${RAVVEN_RTL_HEIGHT} -GNUM_BUFFERS=${RAVVEN_RTL_BUFFERS}
          -GSTRIDE_BYTES=${RAVVEN_RTL_STRIDE} -GBUFFER_BYTES=${RAVVEN_RTL_BUFFER_BYTES}
          -GSEGMENT_CAPACITY=${RAVVEN_RTL_SEGMENT_CAPACITY}
          -CFLAGS "-O2 -fPIC" ${RAVVEN_RTL_SOURCES}
  COMMAND ${RAVVEN_GNU_MAKE} -C ${RAVVEN_RTL_DIR} -f Vravven_frontend.mk verilated.o verilated_threads.o
  DEPENDS ${RAVVEN_RTL_SOURCES}
  COMMENT "Verilating hw/rtl (ravven_frontend, ${RAVVEN_RTL_WIDTH} x ${RAVVEN_RTL_HEIGHT})"
  VERBATIM)
add_custom_target(ravven_tag_rtl_model DEPENDS ${RAVVEN_RTL_LIBS})
target_sources(fpga_emulator PRIVATE ${PROJECT_SOURCE_DIR}/hw/sim/rtl_device.cpp)
target_include_directories(fpga_emulator PRIVATE ${PROJECT_SOURCE_DIR}/hw/sim ${RAVVEN_RTL_DIR}
                           ${RAVVEN_VERILATOR_ROOT}/include ${RAVVEN_VERILATOR_ROOT}/include/vltstd)
target_compile_definitions(fpga_emulator PRIVATE RAVVEN_WITH_RTL RAVVEN_RTL_WIDTH=${RAVVEN_RTL_WIDTH}
                           RAVVEN_RTL_HEIGHT=${RAVVEN_RTL_HEIGHT} RAVVEN_RTL_BUFFERS=${RAVVEN_RTL_BUFFERS})
target_link_libraries(fpga_emulator ${RAVVEN_RTL_LIBS} pthread)
add_dependencies(fpga_emulator ravven_tag_rtl_model)
