# Cross build for the Zynq 7020's Cortex-A9 (armhf: ARMv7-A, NEON, hard float) against a Debian 12
# armhf sysroot made by scripts/arm/sysroot.sh, tests run under qemu-arm-static.
#   cmake -S . -B build-arm -DCMAKE_TOOLCHAIN_FILE=scripts/arm/toolchain-armhf.cmake \
#     -DRAVVEN_ARM_SYSROOT=/path/to/sysroot -DRAVVEN_CORE_ONLY=ON
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR armv7l)
set(CMAKE_LIBRARY_ARCHITECTURE arm-linux-gnueabihf)
set(RAVVEN_ARM_SYSROOT "$ENV{RAVVEN_ARM_SYSROOT}" CACHE PATH "the armhf sysroot (scripts/arm/sysroot.sh)")
# (try_compile projects read the toolchain file again, without the cache: pass it on)
list(APPEND CMAKE_TRY_COMPILE_PLATFORM_VARIABLES RAVVEN_ARM_SYSROOT)
set(ENV{RAVVEN_ARM_SYSROOT} "${RAVVEN_ARM_SYSROOT}")
if(NOT RAVVEN_ARM_SYSROOT)
  message(FATAL_ERROR "set RAVVEN_ARM_SYSROOT to the armhf sysroot (scripts/arm/sysroot.sh makes one)")
endif()
set(CMAKE_SYSROOT ${RAVVEN_ARM_SYSROOT})
set(CMAKE_C_COMPILER arm-linux-gnueabihf-gcc)
set(CMAKE_CXX_COMPILER arm-linux-gnueabihf-g++)
set(RAVVEN_ARM_FLAGS "-mcpu=cortex-a9 -mfpu=neon -mfloat-abi=hard")
# (-Wno-psabi: GCC notes that std::vector of small structs is passed differently since GCC 7.1)
set(RAVVEN_ARM_WARN "-Wno-psabi")
# 64-bit file offsets (LFS): under qemu-user on a 64-bit host, readdir with a 32-bit off_t fails
# with EOVERFLOW on the host's 64-bit directory offsets (test_front_end's include check saw an
# empty src/).
set(RAVVEN_ARM_DEFS "-D_FILE_OFFSET_BITS=64")
set(CMAKE_C_FLAGS_INIT "${RAVVEN_ARM_FLAGS} ${RAVVEN_ARM_DEFS}")
set(CMAKE_CXX_FLAGS_INIT "${RAVVEN_ARM_FLAGS} ${RAVVEN_ARM_DEFS} ${RAVVEN_ARM_WARN}")
# The sysroot's shared libraries depend on others there: let the linker find those too.
set(RAVVEN_ARM_LINK "-Wl,-rpath-link,${RAVVEN_ARM_SYSROOT}/usr/lib/arm-linux-gnueabihf -Wl,-rpath-link,${RAVVEN_ARM_SYSROOT}/lib/arm-linux-gnueabihf")
set(CMAKE_EXE_LINKER_FLAGS_INIT "${RAVVEN_ARM_LINK}")
set(CMAKE_SHARED_LINKER_FLAGS_INIT "${RAVVEN_ARM_LINK}")
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE ONLY)
# CTest runs the armhf binaries through the emulator, with the sysroot as their root for the
# dynamic loader and the shared libraries.
set(CMAKE_CROSSCOMPILING_EMULATOR qemu-arm-static -L ${RAVVEN_ARM_SYSROOT})
# Debian's OpenCVConfig.cmake comes with libopencv-dev, which pulls every OpenCV module (and
# their libraries) in; the sysroot holds only the modules this package links, described by
# scripts/arm/opencv/OpenCVConfig.cmake.
set(OpenCV_DIR ${CMAKE_CURRENT_LIST_DIR}/opencv CACHE PATH "" FORCE)
