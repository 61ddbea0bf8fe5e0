# Verilator testbenches of hw/rtl against the C++ golden model (the core library of src/).
#   make -C hw/sim            build and run the CI slice
#   make -C hw/sim FULL=1     the full frame set
# BUILD: where objects go (default .ws/rtl of the checkout); CORE: the checkout whose src/ and
# include/ give the golden model (default this one).
ROOT   := $(abspath $(dir $(lastword $(MAKEFILE_LIST)))/../..)
BUILD  ?= $(ROOT)/.ws/rtl
CORE   ?= $(ROOT)
RTL    := $(wildcard $(ROOT)/hw/rtl/*.v)
CXX    ?= g++
JOBS   ?= 2
CORE_SRCS := $(wildcard $(CORE)/src/*.cpp)
CORE_OBJS := $(patsubst $(CORE)/src/%.cpp,$(BUILD)/core/%.o,$(CORE_SRCS))
OPENCV_CFLAGS := $(shell pkg-config --cflags opencv4 2>/dev/null)
OPENCV_LIBS   := $(shell pkg-config --libs-only-L opencv4 2>/dev/null) $(if $(OPENCV_CFLAGS),-lopencv_imgcodecs -lopencv_imgproc -lopencv_core)
OPENCV_DEF    := $(if $(OPENCV_CFLAGS),-DRVT_WITH_OPENCV)
PEER   ?= $(ROOT)/../shared/peer-data
IMAGES := $(wildcard $(PEER)/apriltag-test/*.jpg $(PEER)/visp-apriltag/*.png)
TB_ARGS ?= $(if $(FULL),--full) $(if $(IMAGES),--images $(IMAGES))

.PHONY: all run clean
all: run

$(BUILD)/core/%.o: $(CORE)/src/%.cpp
	@mkdir -p $(dir $@)
	$(CXX) -std=c++17 -O2 -I$(CORE)/include -c $< -o $@

$(BUILD)/libcore.a: $(CORE_OBJS)
	ar rcs $@ $^

$(BUILD)/tb_frontend_pixels/Vfrontend_pixels: $(RTL) tb_frontend_pixels.cpp $(BUILD)/libcore.a
	verilator --cc --exe --build -j $(JOBS) -O3 --x-assign fast --x-initial fast \
	  -Wno-WIDTH -Wno-UNUSED -Wno-DECLFILENAME --top-module frontend_pixels \
	  -Mdir $(BUILD)/tb_frontend_pixels -CFLAGS "-std=c++17 -O2 -I$(CORE)/include $(OPENCV_CFLAGS) $(OPENCV_DEF)" \
	  -LDFLAGS "$(BUILD)/libcore.a $(OPENCV_LIBS) -lpthread" \
	  $(RTL) $(abspath tb_frontend_pixels.cpp) -o Vfrontend_pixels

run: $(BUILD)/tb_frontend_pixels/Vfrontend_pixels
	$(BUILD)/tb_frontend_pixels/Vfrontend_pixels $(TB_ARGS)

clean:
	rm -rf $(BUILD)
